//! The designed filters of the default channels as a Bode plot (SVG), for the FMU's
//! documentation page.

use crate::JointDob;
use dob::channel::ChannelDesign;
use fmi2::{Environment, Model};
use std::fmt::Write;
use std::path::Path;

struct Curve<'a> {
    label: &'a str,
    colour: &'a str,
    response: Box<dyn Fn(f64) -> dob::Complex<f64> + 'a>,
}

/// Magnitude (dB) and phase (deg) against frequency (log), from 0.1 Hz to Nyquist.
fn bode_svg(title: &str, nyquist: f64, curves: &[Curve]) -> String {
    let (w, h, left, top, panel) = (760.0, 560.0, 70.0, 40.0, 220.0);
    let (f_lo, f_hi) = (0.1f64, nyquist);
    let x_of = |f: f64| {
        left + (f.log10() - f_lo.log10()) / (f_hi.log10() - f_lo.log10()) * (w - left - 20.0)
    };
    let (db_lo, db_hi) = (-80.0, 10.0);
    let y_db = |db: f64| top + (db_hi - db.clamp(db_lo, db_hi)) / (db_hi - db_lo) * panel;
    let (ph_lo, ph_hi) = (-360.0, 90.0);
    let y_ph =
        |ph: f64| top + panel + 60.0 + (ph_hi - ph.clamp(ph_lo, ph_hi)) / (ph_hi - ph_lo) * panel;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/><text x="{left}" y="20" font-size="14">{title}</text>"#
    );
    for decade in -1..=(f_hi.log10().floor() as i32) {
        let x = x_of(10f64.powi(decade));
        let _ = write!(
            s,
            r##"<line x1="{x:.1}" y1="{top}" x2="{x:.1}" y2="{:.1}" stroke="#ddd"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{} Hz</text>"##,
            top + 2.0 * panel + 60.0,
            top + 2.0 * panel + 75.0,
            10f64.powi(decade)
        );
    }
    for db in [-80, -60, -40, -20, 0] {
        let y = y_db(db as f64);
        let _ = write!(
            s,
            r##"<line x1="{left}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{db} dB</text>"##,
            w - 20.0,
            left - 5.0,
            y + 4.0
        );
    }
    for ph in [-360, -270, -180, -90, 0, 90] {
        let y = y_ph(ph as f64);
        let _ = write!(
            s,
            r##"<line x1="{left}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{ph}°</text>"##,
            w - 20.0,
            left - 5.0,
            y + 4.0
        );
    }
    for (k, c) in curves.iter().enumerate() {
        let mut mag = String::new();
        let mut phase = String::new();
        let mut previous: Option<f64> = None;
        for i in 0..=400 {
            let f = f_lo * (f_hi / f_lo).powf(i as f64 / 400.0);
            let r = (c.response)(f);
            let db = 20.0 * r.norm().max(1e-300).log10();
            let mut p = r.arg().to_degrees();
            if let Some(prev) = previous {
                while p - prev > 180.0 {
                    p -= 360.0;
                }
                while p - prev < -180.0 {
                    p += 360.0;
                }
            }
            previous = Some(p);
            let _ = write!(mag, "{:.1},{:.1} ", x_of(f), y_db(db));
            let _ = write!(phase, "{:.1},{:.1} ", x_of(f), y_ph(p));
        }
        let _ = write!(
            s,
            r#"<polyline fill="none" stroke="{0}" stroke-width="1.5" points="{mag}"/><polyline fill="none" stroke="{0}" stroke-width="1.5" points="{phase}"/><text x="{1:.1}" y="{2:.1}" fill="{0}">{3}</text>"#,
            c.colour,
            w - 220.0,
            top + 15.0 + 15.0 * k as f64,
            c.label
        );
    }
    s.push_str("</svg>\n");
    s
}

/// A section of the documentation page and the files it refers to.
pub struct DocumentationSection {
    pub html: String,
    /// (file name in documentation/, contents)
    pub files: Vec<(String, Vec<u8>)>,
}

/// The design section for the default parameters, with the Bode plot of channel 1.
pub fn design_documentation(resources: &Path) -> Result<DocumentationSection, String> {
    let env = Environment {
        instance_name: "documentation".into(),
        resource_dir: Some(resources.to_path_buf()),
    };
    let mut parameters = JointDob::start(&env)?.parameters;
    JointDob::resolve(&mut parameters, &env)?;
    let built = JointDob::build(&parameters, &env)?;
    // the margins at the start pose of the shipped system
    let config = system_config::SystemConfig::shipped()?;
    let robustness = parameters.robustness(&built.arm, &built.designs, &config.run.q0)?;
    let max_payload = parameters.max_payload;
    let mut margins = String::new();
    for (i, (worst, low, high)) in robustness.iter().enumerate() {
        let _ = write!(
            margins,
            "<tr><td>{}</td><td>{:.3}</td><td>{}</td><td>{low:.4} - {high:.4}</td></tr>",
            i + 1,
            worst.modulus_margin,
            worst.delay_margin
        );
    }
    let design: &ChannelDesign = &built.designs[0];
    let ts = design.params().sample_time;
    let curves = [
        Curve {
            label: "Q_f (low-pass)",
            colour: "#1f77b4",
            response: Box::new(|f| design.q_f().tf.frequency_response(f, ts)),
        },
        Curve {
            label: "B_n Q_d (observer, F_u)",
            colour: "#d62728",
            response: Box::new(|f| design.f_u().frequency_response(f, ts)),
        },
    ];
    let svg = bode_svg(
        &format!(
            "Channel 1, default design: Q_f order {} at {} Hz, T_s = {} s",
            built.effective_settings[0].qf_order, built.effective_settings[0].qf_cutoff, ts
        ),
        0.5 / ts,
        &curves,
    );
    let html = r#"<h2>Design</h2>
<p>Each channel discretises its nominal joint model K_t N / (s (J_n s + b_n)) (or a given
continuous model) exactly by zero-order hold at T_s into B_n / A_n, factors B_n into
cancelable zeros (inside the cancelation radius and away from the negative real axis) and
non-cancelable ones, and builds the Q-filter Q_d = Q_f / (B_n^+ X) where X is the reciprocal
of the non-cancelable zeros outside the unit circle (a stable all-pass) times the DC gain of
those on or inside it. The disturbance estimate is d_hat = Q_d A_n q_meas - Q_d B_n i_cmd,
subtracted from the command. The servo K = S / R (R contains 1 - z^-1) solves
A R + B S = A_c A_o for the requested poles and runs in the anti-windup form
A_o v = T r - S y + (A_o - R) u.</p>
<p>The Bode plot shows the default design of channel 1 (arm lab9): the low-pass Q_f and the
observer's B_n Q_d, which is exactly 1 at DC and falls off above the cut-off.</p>
<img src="bode_channel1.svg" alt="Bode plot of Q_f and B_n Q_d for channel 1"/>
<h2>Robustness margins</h2>
<p>At fmi2ExitInitializationMode every channel's loops (the servo, the servo with the
observer, the observer alone, as far as the channel has them) are closed around the joint
the channel really drives: the arm's rotor on its compliant gear (stiffness, damping, the
current amplifier's lag, exact ZOH) carrying a link whose inertia spans M_ii less the
rotor's over the poses within workspace_halfwidth of the start pose and the payloads up to
max_payload. The modulus margin min |1 + L| and the delay margin (the extra samples of loop
delay at which a mode of the loop grows; a Jacobi master adds one) are the outputs
modulus_margin[n] and delay_margin[n]; a channel below 0.5 or 3 samples is refused
(enforce_margins). The default design (arm lab9, at the shipped start pose, payload up to
"#
    .to_string()
        + &format!(
            "{max_payload} kg):</p>\n<table><tr><th>channel</th><th>modulus margin</th><th>delay \
             margin, samples</th><th>link inertia, kg m2</th></tr>{margins}</table>\n"
        );
    Ok(DocumentationSection {
        html,
        files: vec![("bode_channel1.svg".into(), svg.into_bytes())],
    })
}
