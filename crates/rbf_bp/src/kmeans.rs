//! k-means clustering of the (scaled) training inputs, which places the
//! centres `w_{1,j}` of the Gaussian kernels (27), and the widths `σ_j` derived
//! from the spacing of those centres.
//!
//! Initialisation is k-means++ (Arthur and Vassilvitskii, SODA 2007) driven by
//! the crate's [`Xoshiro256StarStar`], so the same seed gives the same centres
//! on every machine; Lloyd's iterations then run until no point changes its
//! cluster (or an iteration limit). Ties go to the lowest centre index and an
//! emptied cluster is re-seeded at the point farthest from its own centre, so
//! every step is deterministic.

use crate::error::{invalid_parameter, Error, Result};
use crate::prng::Xoshiro256StarStar;

/// Result of [`k_means`].
#[derive(Debug, Clone, PartialEq)]
pub struct Clustering {
    /// The centres, row-major (`k × dim`).
    pub centres: Vec<f64>,
    /// For each point, the index of its centre.
    pub assignments: Vec<usize>,
    /// Lloyd iterations performed.
    pub iterations: usize,
    /// Whether the assignments stopped changing before the iteration limit.
    pub converged: bool,
}

/// Squared Euclidean distance.
pub(crate) fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Index and squared distance of the centre nearest to `point` (lowest index on ties).
fn nearest_centre(point: &[f64], centres: &[f64], dim: usize) -> (usize, f64) {
    let mut best = (0, f64::INFINITY);
    for (index, centre) in centres.chunks_exact(dim).enumerate() {
        let distance = squared_distance(point, centre);
        if distance < best.1 {
            best = (index, distance);
        }
    }
    best
}

/// Clusters `points` (row-major, `dim` values each) into `k` clusters.
///
/// Refuses `k == 0`, fewer points than `k`, and data with fewer than `k`
/// distinct points (k-means++ would have to place two centres on one point,
/// which gives two identical kernels).
pub fn k_means(
    points: &[f64],
    dim: usize,
    k: usize,
    max_iterations: usize,
    rng: &mut Xoshiro256StarStar,
) -> Result<Clustering> {
    if dim == 0 {
        return Err(invalid_parameter("dim", "must be at least 1"));
    }
    if k == 0 {
        return Err(invalid_parameter("rbf_units", "must be at least 1"));
    }
    if max_iterations == 0 {
        // Without one assignment pass the clustering would have no assignments.
        return Err(invalid_parameter(
            "kmeans_max_iterations",
            "must be at least 1",
        ));
    }
    if points.len() % dim != 0 {
        return Err(Error::InvalidSamples(format!(
            "{} values do not form rows of dim = {dim}",
            points.len()
        )));
    }
    let point_count = points.len() / dim;
    if point_count < k {
        return Err(Error::InvalidSamples(format!(
            "{point_count} training inputs cannot place rbf_units = {k} centres"
        )));
    }

    let mut centres = k_means_plus_plus(points, dim, k, rng)?;
    let mut assignments = vec![usize::MAX; point_count];
    let mut sums = vec![0.0; k * dim];
    let mut counts = vec![0usize; k];
    let mut iterations = 0;
    let mut converged = false;
    while iterations < max_iterations {
        iterations += 1;
        let mut changed = false;
        for (point, assignment) in points.chunks_exact(dim).zip(assignments.iter_mut()) {
            let (nearest, _) = nearest_centre(point, &centres, dim);
            if *assignment != nearest {
                *assignment = nearest;
                changed = true;
            }
        }
        if !changed {
            converged = true;
            break;
        }
        sums.fill(0.0);
        counts.fill(0);
        for (point, &assignment) in points.chunks_exact(dim).zip(&assignments) {
            counts[assignment] += 1;
            for (sum, &value) in sums[assignment * dim..(assignment + 1) * dim]
                .iter_mut()
                .zip(point)
            {
                *sum += value;
            }
        }
        for cluster in 0..k {
            let centre = &mut centres[cluster * dim..(cluster + 1) * dim];
            if counts[cluster] > 0 {
                let count = counts[cluster] as f64;
                for (coordinate, &sum) in centre.iter_mut().zip(&sums[cluster * dim..]) {
                    *coordinate = sum / count;
                }
            }
        }
        reseed_empty_clusters(points, dim, &counts, &mut centres, &mut assignments);
    }
    Ok(Clustering {
        centres,
        assignments,
        iterations,
        converged,
    })
}

/// k-means++: the first centre is a uniformly drawn point, each further one a
/// point drawn with probability proportional to its squared distance to the
/// nearest centre chosen so far.
fn k_means_plus_plus(
    points: &[f64],
    dim: usize,
    k: usize,
    rng: &mut Xoshiro256StarStar,
) -> Result<Vec<f64>> {
    let point_count = points.len() / dim;
    let mut centres = Vec::with_capacity(k * dim);
    let first = rng.below(point_count);
    centres.extend_from_slice(&points[first * dim..(first + 1) * dim]);
    let mut nearest_squared: Vec<f64> = points
        .chunks_exact(dim)
        .map(|point| squared_distance(point, &centres))
        .collect();
    for chosen_count in 1..k {
        let total: f64 = nearest_squared.iter().sum();
        if total <= 0.0 {
            return Err(Error::InvalidSamples(format!(
                "the training inputs have only {chosen_count} distinct points, fewer than rbf_units = {k}"
            )));
        }
        let threshold = rng.next_f64() * total;
        let mut cumulative = 0.0;
        // Rounding can leave `threshold` just above the final cumulative sum;
        // the last point with a positive weight is then the right choice.
        let mut chosen = nearest_squared
            .iter()
            .rposition(|&weight| weight > 0.0)
            .unwrap_or(0);
        for (index, &weight) in nearest_squared.iter().enumerate() {
            cumulative += weight;
            if weight > 0.0 && cumulative > threshold {
                chosen = index;
                break;
            }
        }
        let new_centre = &points[chosen * dim..(chosen + 1) * dim];
        centres.extend_from_slice(new_centre);
        for (point, nearest) in points.chunks_exact(dim).zip(nearest_squared.iter_mut()) {
            *nearest = nearest.min(squared_distance(point, new_centre));
        }
    }
    Ok(centres)
}

/// Moves each centre that lost all its points onto the point farthest from its
/// current centre, so that no kernel is wasted.
fn reseed_empty_clusters(
    points: &[f64],
    dim: usize,
    counts: &[usize],
    centres: &mut [f64],
    assignments: &mut [usize],
) {
    for (cluster, &count) in counts.iter().enumerate() {
        if count > 0 {
            continue;
        }
        let mut farthest = None;
        let mut farthest_distance = 0.0;
        for (index, (point, &assignment)) in
            points.chunks_exact(dim).zip(assignments.iter()).enumerate()
        {
            let distance =
                squared_distance(point, &centres[assignment * dim..(assignment + 1) * dim]);
            if distance > farthest_distance {
                farthest = Some(index);
                farthest_distance = distance;
            }
        }
        if let Some(index) = farthest {
            centres[cluster * dim..(cluster + 1) * dim]
                .copy_from_slice(&points[index * dim..(index + 1) * dim]);
            assignments[index] = cluster;
        }
    }
}

/// Widths σ_j of the kernels (27) from the spacing of the centres:
/// `σ_j = width_factor × mean distance from c_j to its nearest_count nearest
/// other centres` (`nearest_count` is capped at `k − 1`).
///
/// Neighbouring kernels then overlap by a similar fraction wherever the data
/// are dense or sparse. With a single centre there is no spacing; its width is
/// `width_factor ×` the root-mean-square distance of the points to it. Every
/// width is at least `min_width`, so that duplicate centres cannot give a zero
/// width and a division by zero in (27). Refuses a ragged or empty `centres`,
/// and a `width_factor` or `min_width` that is not finite and positive.
pub fn widths_from_spacing(
    centres: &[f64],
    dim: usize,
    points: &[f64],
    nearest_count: usize,
    width_factor: f64,
    min_width: f64,
) -> Result<Vec<f64>> {
    if dim == 0 || centres.is_empty() || centres.len() % dim != 0 {
        return Err(invalid_parameter(
            "centres",
            format!(
                "{} values do not form one or more rows of dim = {dim}",
                centres.len()
            ),
        ));
    }
    if points.len() % dim != 0 {
        return Err(Error::InvalidSamples(format!(
            "{} values do not form rows of dim = {dim}",
            points.len()
        )));
    }
    if !(width_factor.is_finite() && width_factor > 0.0) {
        return Err(invalid_parameter(
            "width_factor",
            format!("{width_factor} is not a finite positive number"),
        ));
    }
    if !(min_width.is_finite() && min_width > 0.0) {
        return Err(invalid_parameter(
            "min_width",
            format!("{min_width} is not a finite positive number"),
        ));
    }
    let k = centres.len() / dim;
    if k == 1 {
        let point_count = (points.len() / dim).max(1);
        let mean_squared = points
            .chunks_exact(dim)
            .map(|point| squared_distance(point, centres))
            .sum::<f64>()
            / point_count as f64;
        return Ok(vec![(width_factor * mean_squared.sqrt()).max(min_width)]);
    }
    let neighbours = nearest_count.clamp(1, k - 1);
    let mut distances = Vec::with_capacity(k - 1);
    let widths = centres
        .chunks_exact(dim)
        .enumerate()
        .map(|(index, centre)| {
            distances.clear();
            distances.extend(
                centres
                    .chunks_exact(dim)
                    .enumerate()
                    .filter(|&(other, _)| other != index)
                    .map(|(_, other_centre)| squared_distance(centre, other_centre).sqrt()),
            );
            distances.sort_unstable_by(f64::total_cmp);
            let mean = distances[..neighbours].iter().sum::<f64>() / neighbours as f64;
            (width_factor * mean).max(min_width)
        })
        .collect();
    Ok(widths)
}
