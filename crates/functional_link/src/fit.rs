//! Least squares for the linear layer.

use crate::{Basis, Model};
use nalgebra::DMatrix;

/// How the coefficients are fitted.
#[derive(Clone, Debug, PartialEq)]
pub struct FitOptions {
    /// Ridge term, relative to the mean diagonal of the normal equations: it only has to
    /// keep a basis whose features are nearly dependent over the samples solvable.
    pub ridge: f64,
    /// Threads for the normal equations (at most [`PARTIAL_SUMS`] are used).
    pub threads: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            ridge: 1e-10,
            threads: 1,
        }
    }
}

/// The normal equations are summed over this many fixed ranges of the samples, each on
/// its own thread if there are threads, and the sums added in order: the coefficients are
/// the same bit for bit on any number of threads.
pub const PARTIAL_SUMS: usize = 2;

/// Samples per block of the feature matrix (a block of features is formed, multiplied
/// into the sums and dropped).
const BLOCK: usize = 256;

/// The coefficients of `basis` that fit `targets` (row-major, `outputs` per sample) at
/// `inputs` (row-major, the basis's inputs per sample) in least squares:
/// (F^T F + r I) W = F^T T with r the ridge times the mean diagonal, by Cholesky.
/// `on_progress` gets the number of samples summed so far (from any thread).
pub fn fit(
    basis: Basis,
    inputs: &[f64],
    targets: &[f64],
    outputs: usize,
    options: &FitOptions,
    on_progress: impl Fn(usize) + Sync,
) -> Result<Model, String> {
    let n = basis.inputs();
    if n == 0 || outputs == 0 || inputs.len() % n != 0 || targets.len() % outputs != 0 {
        return Err(format!(
            "{} input values and {} target values are not samples of {n} inputs and {outputs} outputs",
            inputs.len(),
            targets.len()
        ));
    }
    let samples = inputs.len() / n;
    if targets.len() / outputs != samples {
        return Err(format!(
            "{samples} samples of inputs but {} of targets",
            targets.len() / outputs
        ));
    }
    if !(options.ridge.is_finite() && options.ridge >= 0.0) {
        return Err(format!(
            "ridge {} is not a finite non-negative number",
            options.ridge
        ));
    }
    // A model of one zero output, to expand the features with.
    let features = basis.feature_count()?;
    if samples < features {
        return Err(format!(
            "{samples} samples for {features} features: the fit is underdetermined"
        ));
    }
    let expander = Model::new(basis, DMatrix::zeros(1, features))?;
    let ranges: Vec<(usize, usize)> = (0..PARTIAL_SUMS)
        .map(|k| (k * samples / PARTIAL_SUMS, (k + 1) * samples / PARTIAL_SUMS))
        .collect();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let partial = |(from, to): (usize, usize)| {
        let mut gram = DMatrix::<f64>::zeros(features, features);
        let mut moment = DMatrix::<f64>::zeros(features, outputs);
        let mut ws = expander.workspace(1);
        // Row-major features of a block, as a column-major (features x block) matrix.
        let mut block = DMatrix::<f64>::zeros(features, BLOCK);
        let mut block_targets = DMatrix::<f64>::zeros(BLOCK, outputs);
        let mut start = from;
        while start < to {
            let count = BLOCK.min(to - start);
            for k in 0..count {
                let s = start + k;
                let column = &mut block.as_mut_slice()[k * features..(k + 1) * features];
                expander.features(&mut ws, &inputs[s * n..(s + 1) * n], column);
                for m in 0..outputs {
                    block_targets[(k, m)] = targets[s * outputs + m];
                }
            }
            let f = block.columns(0, count);
            gram.gemm(1.0, &f, &f.transpose(), 1.0);
            moment.gemm(1.0, &f, &block_targets.rows(0, count), 1.0);
            start += count;
            on_progress(done.fetch_add(count, std::sync::atomic::Ordering::Relaxed) + count);
        }
        (gram, moment)
    };
    let sums: Vec<(DMatrix<f64>, DMatrix<f64>)> = if options.threads > 1 {
        std::thread::scope(|scope| {
            let handles: Vec<_> = ranges
                .iter()
                .map(|&range| {
                    let partial = &partial;
                    scope.spawn(move || partial(range))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .map_err(|_| "a thread of the fit stopped".to_string())
                })
                .collect::<Result<Vec<_>, _>>()
        })?
    } else {
        ranges.iter().map(|&range| partial(range)).collect()
    };
    let mut sums = sums.into_iter();
    let (mut gram, mut moment) = sums.next().expect("PARTIAL_SUMS > 0");
    for (g, m) in sums {
        gram += g;
        moment += m;
    }
    let ridge = options.ridge * gram.trace() / features as f64;
    for i in 0..features {
        gram[(i, i)] += ridge;
    }
    let cholesky = gram.cholesky().ok_or_else(|| {
        "the normal equations are not positive definite: the features are dependent over the samples (raise the ridge or the samples)".to_string()
    })?;
    let solution = cholesky.solve(&moment);
    Model::new(expander.basis().clone(), solution.transpose())
}
