//! Spatial vector algebra (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 2) in
//! Pinocchio's layout.
//!
//! * A motion (twist, spatial acceleration, joint axis) is `[linear; angular]`: the linear
//!   part is the velocity (acceleration) of the body point that is at the origin of the
//!   frame the vector is expressed in.
//! * A force (wrench) is `[force; moment]`, the moment taken about that origin.
//! * A placement `a_M_b` ([`IsometryMatrix3`]) maps coordinates in frame b to frame a;
//!   [`act_motion`] re-expresses a motion given in b in frame a, [`act_inv_motion`] goes back.
//! * A [`SpatialInertia`] is kept in the form that is linear in the ten inertial parameters:
//!   mass m, first moment h = m c and rotational inertia about the frame origin.

use nalgebra::{IsometryMatrix3, Matrix3, Matrix6, SMatrix, SVector, Vector3, Vector6};
use std::ops::{Add, AddAssign, Sub};

/// A spatial motion vector `[linear; angular]`.
pub type Motion = Vector6<f64>;

/// A spatial force vector `[force; moment]`.
pub type Force = Vector6<f64>;

/// The ten inertial parameters of a rigid body in Pinocchio's order (see
/// `pin.Inertia.toDynamicParameters()`):
/// `[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`, the rotational inertia
/// taken about the frame origin.
pub type DynamicParameters = SVector<f64, 10>;

/// The 6 x 10 matrix `A(m)` with `I m = A(m) θ` for every inertia with parameters θ.
pub type InertiaRegressor = SMatrix<f64, 6, 10>;

/// `[linear; angular]` from its two parts.
pub fn motion(linear: &Vector3<f64>, angular: &Vector3<f64>) -> Motion {
    Motion::new(
        linear.x, linear.y, linear.z, angular.x, angular.y, angular.z,
    )
}

/// The linear part (rows 0..3) of a motion or force.
pub fn linear(v: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// The angular part (rows 3..6) of a motion or force.
pub fn angular(v: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(v[3], v[4], v[5])
}

/// The motion cross product `v × m` (Featherstone (2.31)):
/// `[ω × m_lin + v_lin × m_ang; ω × m_ang]`.
pub fn cross_motion(v: &Motion, m: &Motion) -> Motion {
    let (vl, va) = (linear(v), angular(v));
    let (ml, ma) = (linear(m), angular(m));
    motion(&(va.cross(&ml) + vl.cross(&ma)), &va.cross(&ma))
}

/// The force cross product `v ×* f` (Featherstone (2.32)): `[ω × f; ω × n + v_lin × f]`.
pub fn cross_force(v: &Motion, f: &Force) -> Force {
    let (vl, va) = (linear(v), angular(v));
    let (fl, fa) = (linear(f), angular(f));
    motion(&va.cross(&fl), &(va.cross(&fa) + vl.cross(&fl)))
}

/// The matrix of `m ↦ v × m`.
pub fn cross_motion_matrix(v: &Motion) -> Matrix6<f64> {
    let (vl, va) = (linear(v).cross_matrix(), angular(v).cross_matrix());
    let mut x = Matrix6::zeros();
    x.fixed_view_mut::<3, 3>(0, 0).copy_from(&va);
    x.fixed_view_mut::<3, 3>(0, 3).copy_from(&vl);
    x.fixed_view_mut::<3, 3>(3, 3).copy_from(&va);
    x
}

/// The matrix of `f ↦ v ×* f` (equal to `-(v ×)ᵀ`).
pub fn cross_force_matrix(v: &Motion) -> Matrix6<f64> {
    let (vl, va) = (linear(v).cross_matrix(), angular(v).cross_matrix());
    let mut x = Matrix6::zeros();
    x.fixed_view_mut::<3, 3>(0, 0).copy_from(&va);
    x.fixed_view_mut::<3, 3>(3, 0).copy_from(&vl);
    x.fixed_view_mut::<3, 3>(3, 3).copy_from(&va);
    x
}

/// The matrix `f ×̄*` of `m ↦ m ×* f` for a fixed force f (Echeandia & Wensing, "Numerical
/// methods to compute the Coriolis matrix and Christoffel symbols for rigid-body systems",
/// J. Comput. Nonlinear Dynam. 16(9), 2021, eq. (11)): `[[0, -f×], [-f×, -n×]]`, a skew
/// matrix.
pub fn cross_force_bar_matrix(f: &Force) -> Matrix6<f64> {
    let (fl, fa) = (linear(f).cross_matrix(), angular(f).cross_matrix());
    let mut x = Matrix6::zeros();
    x.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-fl));
    x.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-fl));
    x.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-fa));
    x
}

/// A motion given in frame b, expressed in frame a (`x = a_M_b`; Featherstone (2.24)).
pub fn act_motion(x: &IsometryMatrix3<f64>, m: &Motion) -> Motion {
    let r = x.rotation.matrix();
    let p = &x.translation.vector;
    let w = r * angular(m);
    motion(&(r * linear(m) + p.cross(&w)), &w)
}

/// A motion given in frame a, expressed in frame b (`x = a_M_b`).
pub fn act_inv_motion(x: &IsometryMatrix3<f64>, m: &Motion) -> Motion {
    let rt = x.rotation.matrix().transpose();
    let p = &x.translation.vector;
    let w = angular(m);
    motion(&(rt * (linear(m) - p.cross(&w))), &(rt * w))
}

/// A force given in frame b, expressed in frame a (`x = a_M_b`).
pub fn act_force(x: &IsometryMatrix3<f64>, f: &Force) -> Force {
    let r = x.rotation.matrix();
    let p = &x.translation.vector;
    let fl = r * linear(f);
    motion(&fl, &(r * angular(f) + p.cross(&fl)))
}

/// The spatial inertia of a rigid body in some frame, in the form that is linear in the
/// inertial parameters: sums of inertias are inertias of the combined bodies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialInertia {
    /// m, kg.
    pub mass: f64,
    /// h = m c, the first moment of mass about the frame origin, kg m.
    pub first_moment: Vector3<f64>,
    /// The rotational inertia about the frame origin in the frame's axes, kg m^2.
    pub rotational: Matrix3<f64>,
}

impl Default for SpatialInertia {
    fn default() -> Self {
        Self::zero()
    }
}

impl SpatialInertia {
    /// No mass.
    pub fn zero() -> Self {
        Self {
            mass: 0.0,
            first_moment: Vector3::zeros(),
            rotational: Matrix3::zeros(),
        }
    }

    /// A body of `mass` with centre of mass `com` and rotational inertia `inertia_about_com`
    /// about it (frame axes): Steiner's theorem `I_o = I_c + m (|c|² 1 - c cᵀ)`.
    pub fn from_mass_com_inertia(
        mass: f64,
        com: &Vector3<f64>,
        inertia_about_com: &Matrix3<f64>,
    ) -> Self {
        Self {
            mass,
            first_moment: com * mass,
            rotational: inertia_about_com + steiner(mass, com),
        }
    }

    /// The inertia with the parameters θ (order of [`DynamicParameters`]).
    pub fn from_dynamic_parameters(theta: &DynamicParameters) -> Self {
        let t = theta;
        Self {
            mass: t[0],
            first_moment: Vector3::new(t[1], t[2], t[3]),
            rotational: Matrix3::new(t[4], t[5], t[7], t[5], t[6], t[8], t[7], t[8], t[9]),
        }
    }

    /// The parameters θ (order of [`DynamicParameters`]).
    pub fn dynamic_parameters(&self) -> DynamicParameters {
        let (h, i) = (&self.first_moment, &self.rotational);
        DynamicParameters::from_column_slice(&[
            self.mass,
            h.x,
            h.y,
            h.z,
            i[(0, 0)],
            i[(0, 1)],
            i[(1, 1)],
            i[(0, 2)],
            i[(1, 2)],
            i[(2, 2)],
        ])
    }

    /// The centre of mass, `h / m` (None for no mass).
    pub fn com(&self) -> Option<Vector3<f64>> {
        (self.mass != 0.0).then(|| self.first_moment / self.mass)
    }

    /// The rotational inertia about the centre of mass (None for no mass).
    pub fn rotational_about_com(&self) -> Option<Matrix3<f64>> {
        self.com().map(|c| self.rotational - steiner(self.mass, &c))
    }

    /// The momentum `I m` of a body moving with `m` (Featherstone (2.63), about the origin):
    /// `[m v + ω × h; h × v + I_o ω]`.
    pub fn apply(&self, m: &Motion) -> Force {
        let (v, w) = (linear(m), angular(m));
        let h = &self.first_moment;
        motion(
            &(v * self.mass + w.cross(h)),
            &(h.cross(&v) + self.rotational * w),
        )
    }

    /// The 6 x 6 matrix `[[m 1, -h×], [h×, I_o]]`.
    pub fn matrix(&self) -> Matrix6<f64> {
        let hx = self.first_moment.cross_matrix();
        let mut x = Matrix6::zeros();
        x.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * self.mass));
        x.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-hx));
        x.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.rotational);
        x
    }

    /// This inertia (given in frame b) expressed in frame a, `x = a_M_b`: with `h' = R h`,
    /// `I_o' = R I_o Rᵀ + 2 (p·h') 1 - h' pᵀ - p h'ᵀ + m (|p|² 1 - p pᵀ)`, which holds for
    /// every parameter vector (also a massless or a non-physical one).
    pub fn transformed(&self, x: &IsometryMatrix3<f64>) -> Self {
        let r = x.rotation.matrix();
        let p = &x.translation.vector;
        let h = r * self.first_moment;
        let cross_terms =
            Matrix3::identity() * (2.0 * p.dot(&h)) - h * p.transpose() - p * h.transpose();
        Self {
            mass: self.mass,
            first_moment: h + p * self.mass,
            rotational: r * self.rotational * r.transpose() + cross_terms + steiner(self.mass, p),
        }
    }
}

impl Add for SpatialInertia {
    type Output = Self;
    fn add(self, other: Self) -> Self {
        Self {
            mass: self.mass + other.mass,
            first_moment: self.first_moment + other.first_moment,
            rotational: self.rotational + other.rotational,
        }
    }
}

impl Sub for SpatialInertia {
    type Output = Self;
    fn sub(self, other: Self) -> Self {
        Self {
            mass: self.mass - other.mass,
            first_moment: self.first_moment - other.first_moment,
            rotational: self.rotational - other.rotational,
        }
    }
}

impl AddAssign for SpatialInertia {
    fn add_assign(&mut self, other: Self) {
        *self = *self + other;
    }
}

/// `m (|c|² 1 - c cᵀ)`: the rotational inertia of a point mass m at c about the origin.
pub fn steiner(mass: f64, c: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * mass
}

/// `A(m)` with `I m = A(m) θ` (the "body regressor" of Atkeson, An & Hollerbach 1986, in
/// the parameter order of [`DynamicParameters`]):
/// linear rows `m v + ω × h`, angular rows `-v × h + I_o ω`.
pub fn inertia_regressor(m: &Motion) -> InertiaRegressor {
    let (v, w) = (linear(m), angular(m));
    let mut a = InertiaRegressor::zeros();
    a.fixed_view_mut::<3, 1>(0, 0).copy_from(&v);
    a.fixed_view_mut::<3, 3>(0, 1).copy_from(&w.cross_matrix());
    a.fixed_view_mut::<3, 3>(3, 1)
        .copy_from(&(-v.cross_matrix()));
    // [I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] in columns 4..10.
    a[(3, 4)] = w.x;
    a[(3, 5)] = w.y;
    a[(3, 7)] = w.z;
    a[(4, 5)] = w.x;
    a[(4, 6)] = w.y;
    a[(4, 8)] = w.z;
    a[(5, 7)] = w.x;
    a[(5, 8)] = w.y;
    a[(5, 9)] = w.z;
    a
}

/// The Coriolis bias `B(I, V) W` of a body with inertia I moving with V, applied to a
/// second motion W (Echeandia & Wensing 2021, eq. (13)):
/// `B(I, V) = ½ [(V ×*) I - I (V ×) + (I V) ×̄*]`, so that
/// `B(I, V) W = ½ [V ×* (I W) - I (V × W) + W ×* (I V)]`.
/// `B(I, V) V = V ×* I V` is the velocity-product force of the Newton–Euler equations, and
/// `B + Bᵀ = İ = (V ×*) I - I (V ×)`, which makes `Ṁ - 2C` skew-symmetric.
pub fn coriolis_bias(inertia: &SpatialInertia, v: &Motion, w: &Motion) -> Force {
    (cross_force(v, &inertia.apply(w)) - inertia.apply(&cross_motion(v, w))
        + cross_force(w, &inertia.apply(v)))
        * 0.5
}

/// The matrix `B(I, V)` of [`coriolis_bias`].
pub fn coriolis_bias_matrix(inertia: &SpatialInertia, v: &Motion) -> Matrix6<f64> {
    let i = inertia.matrix();
    (cross_force_matrix(v) * i - i * cross_motion_matrix(v)
        + cross_force_bar_matrix(&inertia.apply(v)))
        * 0.5
}

/// The regressor of [`coriolis_bias`]: `B(I, V) W = Φ(V, W) θ` with
/// `Φ(V, W) = ½ [(V ×*) A(W) - A(V × W) + (W ×*) A(V)]`.
pub fn coriolis_bias_regressor(v: &Motion, w: &Motion) -> InertiaRegressor {
    (cross_force_matrix(v) * inertia_regressor(w) - inertia_regressor(&cross_motion(v, w))
        + cross_force_matrix(w) * inertia_regressor(v))
        * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Translation3};

    fn sample_inertia() -> SpatialInertia {
        let ic = Matrix3::new(0.3, 0.01, -0.02, 0.01, 0.25, 0.03, -0.02, 0.03, 0.2);
        SpatialInertia::from_mass_com_inertia(2.5, &Vector3::new(0.1, -0.2, 0.3), &ic)
    }

    fn placement() -> IsometryMatrix3<f64> {
        IsometryMatrix3::from_parts(
            Translation3::new(0.4, -1.2, 0.7),
            Rotation3::from_euler_angles(0.3, -0.8, 1.9),
        )
    }

    fn close(a: &Matrix6<f64>, b: &Matrix6<f64>) -> bool {
        (a - b).abs().max() <= 1e-13 * (1.0 + a.abs().max())
    }

    #[test]
    fn dynamic_parameters_match_pinocchio_order() {
        // pin.Inertia(2, [0.1, 0.2, 0.3], I).toDynamicParameters() with
        // I = [[1, .1, .2], [.1, 2, .3], [.2, .3, 3]]:
        let ic = Matrix3::new(1.0, 0.1, 0.2, 0.1, 2.0, 0.3, 0.2, 0.3, 3.0);
        let i = SpatialInertia::from_mass_com_inertia(2.0, &Vector3::new(0.1, 0.2, 0.3), &ic);
        let expected = [2.0, 0.2, 0.4, 0.6, 1.26, 0.06, 2.2, 0.14, 0.18, 3.1];
        for (got, want) in i.dynamic_parameters().iter().zip(expected) {
            assert!((got - want).abs() < 1e-14, "{got} vs {want}");
        }
        let back = SpatialInertia::from_dynamic_parameters(&i.dynamic_parameters());
        assert_eq!(back, i);
        assert!((back.rotational_about_com().unwrap() - ic).abs().max() < 1e-14);
    }

    #[test]
    fn transformed_inertia_is_the_congruence_of_the_matrix() {
        // I_a = X*ᵀ... in matrix form: I_a = X_f I_b X_f⁻¹ with X_f the force transform.
        let (i, x) = (sample_inertia(), placement());
        let mut xf = Matrix6::zeros();
        for k in 0..6 {
            let e = Vector6::from_fn(|r, _| if r == k { 1.0 } else { 0.0 });
            xf.set_column(k, &act_force(&x, &e));
        }
        let mut xm_inv = Matrix6::zeros();
        for k in 0..6 {
            let e = Vector6::from_fn(|r, _| if r == k { 1.0 } else { 0.0 });
            xm_inv.set_column(k, &act_inv_motion(&x, &e));
        }
        let expected = xf * i.matrix() * xm_inv;
        assert!(close(&i.transformed(&x).matrix(), &expected));
        // Motions round-trip.
        let m = Motion::new(0.1, -0.4, 0.2, 1.0, 0.5, -0.3);
        let back = act_inv_motion(&x, &act_motion(&x, &m));
        assert!((back - m).abs().max() < 1e-15);
    }

    #[test]
    fn regressors_are_linear_maps_of_theta() {
        let i = sample_inertia();
        let theta = i.dynamic_parameters();
        let v = Motion::new(0.3, -0.1, 0.7, -0.5, 0.2, 0.9);
        let w = Motion::new(-0.2, 0.4, 0.1, 0.6, -0.8, 0.05);
        assert!((inertia_regressor(&v) * theta - i.apply(&v)).abs().max() < 1e-15);
        let bias = coriolis_bias(&i, &v, &w);
        assert!((coriolis_bias_regressor(&v, &w) * theta - bias).abs().max() < 1e-14);
        assert!((coriolis_bias_matrix(&i, &v) * w - bias).abs().max() < 1e-14);
        // B(V) V is the Newton–Euler velocity product; B + Bᵀ = İ.
        let nv = cross_force(&v, &i.apply(&v));
        assert!((coriolis_bias(&i, &v, &v) - nv).abs().max() < 1e-15);
        let b = coriolis_bias_matrix(&i, &v);
        let idot = cross_force_matrix(&v) * i.matrix() - i.matrix() * cross_motion_matrix(&v);
        assert!(close(&(b + b.transpose()), &idot));
        // f ×̄* is skew.
        let fb = cross_force_bar_matrix(&w);
        assert!(close(&fb, &(-fb.transpose())));
        assert!(
            (cross_motion_matrix(&v) * w - cross_motion(&v, &w))
                .abs()
                .max()
                < 1e-15
        );
    }
}
