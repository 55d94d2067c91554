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
        if ws.features.len() != n * ws.columns || ws.scaled.len() != self.inputs() {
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
        // The coefficients are the cost (outputs x features of them against a few features
        // per input): each output's row is read once and its dot product with every input's
        // features taken in LANES independent partial sums (a single running sum would wait
        // on each addition), added in a fixed order.
        let features = &ws.features;
        let column = |k: usize| &features[k * n..(k + 1) * n];
        for (j, row) in self.coefficient_rows().enumerate() {
            // The inputs that want output j: a prefix, since the lengths do not increase.
            let wanted = outputs.iter().take_while(|o| o.len() > j).count();
            match wanted {
                0 => break,
                1 => put(outputs, j, dots(row, [column(0)])),
                2 => put(outputs, j, dots(row, [column(0), column(1)])),
                3 => put(outputs, j, dots(row, [column(0), column(1), column(2)])),
                _ => put(
                    outputs,
                    j,
                    dots(row, [column(0), column(1), column(2), column(3)]),
                ),
            }
        }
        Ok(())
    }
}

/// `values[k]` into output `k`'s element `j`.
fn put<const K: usize>(outputs: &mut [&mut [f64]], j: usize, values: [f64; K]) {
    for (output, value) in outputs.iter_mut().zip(values) {
        output[j] = value;
    }
}

/// The dot products of `row` with each of `columns` (all of its length), each in [`LANES`]
/// partial sums added in a fixed order: the same bits for the same inputs.
fn dots<const K: usize>(row: &[f64], columns: [&[f64]; K]) -> [f64; K] {
    let mut partial = [[0.0f64; LANES]; K];
    let mut chunks = columns.map(|c| c.chunks_exact(LANES));
    let weights = row.chunks_exact(LANES);
    let rest = weights.remainder();
    for w in weights {
        for (sums, chunk) in partial.iter_mut().zip(chunks.iter_mut()) {
            let phi = chunk.next().expect("columns as long as the row");
            for l in 0..LANES {
                sums[l] += w[l] * phi[l];
            }
        }
    }
    let mut result = [0.0; K];
    for ((r, sums), chunk) in result.iter_mut().zip(&partial).zip(&chunks) {
        let tail: f64 = rest
            .iter()
            .zip(chunk.remainder())
            .map(|(w, phi)| w * phi)
            .sum();
        *r = sums.iter().sum::<f64>() + tail;
    }
    result
}
