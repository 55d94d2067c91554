//! A functional-link network (Y.-H. Pao, "Adaptive Pattern Recognition and Neural
//! Networks", 1989): the input is expanded in a fixed basis and one linear layer maps the
//! expansion to the outputs, so that the layer is fitted by linear least squares: one
//! solve, reproducible bit for bit, no epochs.
//!
//! The basis ([`Basis`]) is made for functions that are smooth in some inputs and of known
//! polynomial form in others, as a mechanism's quasi-static loads are: transcendental in
//! the joint angles, linear in the accelerations, quadratic in the rates. Each input is
//! mapped affinely from its declared interval onto [-1, 1]. A [`Term`] is a family of
//! features: every product of one input from each of its `factors` groups, times every
//! product of Legendre polynomials P_k of the `smooth` inputs whose degrees sum to at most
//! the term's `degree`. Legendre polynomials because they are orthogonal on [-1, 1]: with
//! inputs spread over their intervals the least-squares problem stays well conditioned
//! where monomials of degree 4 would not.
//!
//! - [`Model`]: a basis and its coefficients; [`Model::evaluate`] takes several inputs at
//!   once, so that the coefficients are read once for all of them (they are the cost), and
//!   allocates nothing.
//! - [`fit`]: the coefficients from samples by ridge-regularised normal equations.
//! - [`ModelFile`]: the versioned JSON file, checked on loading.

mod basis;
mod file;
mod fit;

pub use basis::{Basis, Term};
pub use file::{ModelFile, FORMAT, FORMAT_VERSION};
pub use fit::{fit, FitOptions};

use nalgebra::DMatrix;

/// A basis and the coefficients of its linear layer.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    basis: Basis,
    expansion: basis::Expansion,
    /// The coefficients output by output (outputs × features, row-major): the evaluation's
    /// dot products read each output's row once, for all its inputs.
    by_output: Vec<f64>,
}

/// Independent partial sums of a dot product in [`Model::evaluate`].
const LANES: usize = 8;
/// The most inputs one [`Model::evaluate`] takes.
pub const MAX_COLUMNS: usize = 4;

/// The buffers of [`Model::evaluate`] for up to `columns` inputs at once.
#[derive(Clone, Debug)]
pub struct Workspace {
    scaled: Vec<f64>,
    legendre: Vec<f64>,
    smooth: Vec<f64>,
    /// features × columns, column-major: one input's features are contiguous.
    features: Vec<f64>,
    /// Per output, the dot products' partial sums (see [`dot_products`]).
    partial: Vec<[[f64; LANES]; MAX_COLUMNS]>,
    columns: usize,
}

impl Workspace {
    /// How many inputs one [`Model::evaluate`] takes.
    pub fn columns(&self) -> usize {
        self.columns
    }
}

impl Model {
    /// The model of `basis` with `coefficients` (outputs × [`Basis::feature_count`]).
    pub fn new(basis: Basis, coefficients: DMatrix<f64>) -> Result<Self, String> {
        let expansion = basis.expansion()?;
        if coefficients.ncols() != expansion.feature_count() || coefficients.nrows() == 0 {
            return Err(format!(
                "{} x {} coefficients, the basis needs outputs x {}",
                coefficients.nrows(),
                coefficients.ncols(),
                expansion.feature_count()
            ));
        }
        if let Some(k) = coefficients.iter().position(|c| !c.is_finite()) {
            return Err(format!("coefficient {k} is not finite"));
        }
        // Column-major storage of the transpose is the row-major original.
        let by_output = coefficients.transpose().as_slice().to_vec();
        Ok(Self {
            basis,
            expansion,
            by_output,
        })
    }

    pub fn basis(&self) -> &Basis {
        &self.basis
    }

    /// The coefficients, one row of [`Self::feature_count`] values per output.
    pub fn coefficient_rows(&self) -> std::slice::ChunksExact<'_, f64> {
        self.by_output.chunks_exact(self.feature_count())
    }

    pub fn inputs(&self) -> usize {
        self.basis.inputs()
    }

    pub fn outputs(&self) -> usize {
        self.by_output.len() / self.feature_count()
    }

    pub fn feature_count(&self) -> usize {
        self.expansion.feature_count()
    }

    /// Buffers for up to `columns` inputs per [`Self::evaluate`] (at most [`MAX_COLUMNS`]).
    pub fn workspace(&self, columns: usize) -> Workspace {
        let columns = columns.clamp(1, MAX_COLUMNS);
        Workspace {
            scaled: vec![0.0; self.inputs()],
            legendre: vec![0.0; self.expansion.legendre_len()],
            smooth: vec![0.0; self.expansion.smooth_len()],
            features: vec![0.0; self.feature_count() * columns],
            partial: vec![[[0.0; LANES]; MAX_COLUMNS]; self.outputs()],
            columns,
        }
    }

    /// The features of `input` into `features` (length [`Self::feature_count`]).
    pub fn features(&self, ws: &mut Workspace, input: &[f64], features: &mut [f64]) {
        self.basis.scale(input, &mut ws.scaled);
        self.expansion
            .expand(&ws.scaled, &mut ws.legendre, &mut ws.smooth, features);
    }

    /// The outputs of each of `inputs` (at most [`Workspace::columns`], each of
    /// [`Self::inputs`] values) into `outputs` (as many): each gets the model's first
    /// `outputs[k].len()` outputs (at most [`Self::outputs`], and no output slice longer
    /// than the one before it), so that a caller who needs only some outputs at some
    /// inputs pays only for those. Allocates nothing. An input outside its interval is evaluated as given (the caller
    /// owns the domain).
    pub fn evaluate(
        &self,
        ws: &mut Workspace,
        inputs: &[&[f64]],
        outputs: &mut [&mut [f64]],
    ) -> Result<(), String> {
        let count = inputs.len();
        if count == 0 {
            return Ok(());
        }
        let n = self.feature_count();
        if ws.features.len() != n * ws.columns
            || ws.scaled.len() != self.inputs()
            || ws.partial.len() != self.outputs()
        {
            return Err("the workspace is not this model's (Model::workspace)".into());
        }
        if count > ws.columns() || outputs.len() != count {
            return Err(format!(
                "{count} inputs and {} outputs for a workspace of {} columns",
                outputs.len(),
                ws.columns()
            ));
        }
        if let Some(bad) = inputs.iter().find(|x| x.len() != self.inputs()) {
            return Err(format!(
                "an input of {} values, the model takes {}",
                bad.len(),
                self.inputs()
            ));
        }
        if outputs
            .iter()
            .any(|y| y.is_empty() || y.len() > self.outputs())
            || outputs.windows(2).any(|w| w[1].len() > w[0].len())
        {
            return Err(format!(
                "outputs of {:?} values: each of 1 to {} values, none longer than the one before",
                outputs.iter().map(|y| y.len()).collect::<Vec<_>>(),
                self.outputs()
            ));
        }
        for (k, input) in inputs.iter().enumerate() {
            self.basis.scale(input, &mut ws.scaled);
            self.expansion.expand(
                &ws.scaled,
                &mut ws.legendre,
                &mut ws.smooth,
                &mut ws.features[k * n..(k + 1) * n],
            );
        }
        dot_products(&self.by_output, &ws.features, n, outputs, &mut ws.partial);
        Ok(())
    }
}

/// Feature chunks of [`LANES`] per block of [`dot_products`]: 64 chunks of four inputs'
/// features are 16 KB, which stay in the first-level cache while every output's
/// coefficients over them stream past.
const BLOCK: usize = 64;

/// Into element `j` of each of `outputs` (one per input, its features column `k` of
/// `features`, columns and rows of `by_output` of `n`): the dot product of output `j`'s
/// coefficient row with the input's features. The coefficients are the cost (outputs ×
/// features of them against a few inputs): each is read once for every input that wants its
/// output, into one of [`LANES`] independent partial sums (a single running sum would wait
/// on each addition), kept per output in `partial`; the lanes are added in order, then the
/// products after the last whole chunk. Each partial sum adds its products in feature order,
/// so the result is the same bits whatever the block and whether the AVX clone runs (its
/// wider registers hold more lanes; Rust never fuses a multiply and an add). Why blocks: an
/// input's features (45 KB for the correction network) do not stay in the first-level cache
/// while a whole row streams past them; blocked, they do, and the correction network's
/// products took 22 instead of 41 us (one run of each on this machine's AMD EPYC).
#[multiversion::multiversion(targets("x86_64+avx"))]
fn dot_products(
    by_output: &[f64],
    features: &[f64],
    n: usize,
    outputs: &mut [&mut [f64]],
    partial: &mut [[[f64; LANES]; MAX_COLUMNS]],
) {
    let whole = n / LANES * LANES;
    let column = |k: usize| &features[k * n..(k + 1) * n];
    // The inputs that want output j: a prefix, since the lengths do not increase.
    let wanted: [usize; MAX_COLUMNS] =
        std::array::from_fn(|k| outputs.get(k).map_or(0, |o| o.len()));
    let inputs_of = |j: usize| wanted.iter().take_while(|&&len| len > j).count();
    partial.fill([[0.0; LANES]; MAX_COLUMNS]);
    for start in (0..whole).step_by(BLOCK * LANES) {
        let end = (start + BLOCK * LANES).min(whole);
        let block = |k: usize| &column(k)[start..end];
        for (j, sums) in partial.iter_mut().enumerate() {
            let row = &by_output[j * n + start..j * n + end];
            match inputs_of(j) {
                0 => break,
                1 => accumulate(row, [block(0)], sums),
                2 => accumulate(row, [block(0), block(1)], sums),
                3 => accumulate(row, [block(0), block(1), block(2)], sums),
                _ => accumulate(row, [block(0), block(1), block(2), block(3)], sums),
            }
        }
    }
    for (j, sums) in partial.iter().enumerate() {
        let rest = &by_output[j * n + whole..(j + 1) * n];
        for (k, output) in outputs.iter_mut().enumerate().take(inputs_of(j)) {
            let tail: f64 = rest
                .iter()
                .zip(&column(k)[whole..])
                .map(|(w, phi)| w * phi)
                .sum();
            output[j] = sums[k].iter().sum::<f64>() + tail;
        }
    }
}

/// Adds each chunk of [`LANES`] coefficients of `row` times the same chunk of every column
/// (as long as `row`) to the column's partial sums, lane by lane (kept in registers over
/// the block).
#[inline(always)]
fn accumulate<const K: usize>(
    row: &[f64],
    columns: [&[f64]; K],
    sums: &mut [[f64; LANES]; MAX_COLUMNS],
) {
    let mut local: [[f64; LANES]; K] = std::array::from_fn(|k| sums[k]);
    let mut chunks = columns.map(|c| c.chunks_exact(LANES));
    for w in row.chunks_exact(LANES) {
        for (acc, column) in local.iter_mut().zip(chunks.iter_mut()) {
            let phi = column.next().expect("columns as long as the row");
            for l in 0..LANES {
                acc[l] += w[l] * phi[l];
            }
        }
    }
    sums[..K].copy_from_slice(&local);
}
