//! k-means on synthetic clusters whose centres are known, and the widths
//! from centre spacing against values worked out by hand.

use rbf_bp::kmeans::{k_means, widths_from_spacing};
use rbf_bp::{Error, Xoshiro256StarStar};

/// Four clusters in 3-D around known centres, 30 points each, uniformly
/// jittered by at most ±0.2 per axis (the centres are at least 4 apart).
fn clustered_points(seed: u64) -> (Vec<f64>, Vec<[f64; 3]>, Vec<usize>) {
    let true_centres = vec![
        [0.0, 0.0, 0.0],
        [4.0, 0.0, 1.0],
        [0.0, 5.0, -1.0],
        [-3.0, -3.0, 3.0],
    ];
    let mut rng = Xoshiro256StarStar::from_seed(seed);
    let mut points = Vec::new();
    let mut labels = Vec::new();
    // Interleave the clusters so that the input order carries no hint.
    for _ in 0..30 {
        for (label, centre) in true_centres.iter().enumerate() {
            for coordinate in centre {
                points.push(coordinate + rng.uniform(-0.2, 0.2));
            }
            labels.push(label);
        }
    }
    (points, true_centres, labels)
}

#[test]
fn finds_well_separated_clusters_for_every_seed() {
    for seed in 0..20 {
        let (points, true_centres, labels) = clustered_points(100 + seed);
        let mut rng = Xoshiro256StarStar::from_seed(seed);
        let clustering = k_means(&points, 3, 4, 100, &mut rng).expect("valid data");
        assert!(clustering.converged, "seed {seed}");

        // Each found centre lies within the jitter of exactly one true centre
        // (the mean of 30 jitters is within 0.2 of it, typically ~0.02).
        let mut matched = [usize::MAX; 4];
        for (found_index, found) in clustering.centres.chunks_exact(3).enumerate() {
            let nearest = true_centres
                .iter()
                .position(|centre| centre.iter().zip(found).all(|(a, b)| (a - b).abs() < 0.1))
                .unwrap_or_else(|| panic!("seed {seed}: centre {found:?} is near no true centre"));
            matched[found_index] = nearest;
        }
        let mut sorted = matched;
        sorted.sort_unstable();
        assert_eq!(
            sorted,
            [0, 1, 2, 3],
            "seed {seed}: two centres in one cluster"
        );

        // The partition is the generating one, up to relabelling.
        for (assignment, &label) in clustering.assignments.iter().zip(&labels) {
            assert_eq!(matched[*assignment], label, "seed {seed}");
        }
    }
}

#[test]
fn is_deterministic_for_a_seed() {
    let (points, _, _) = clustered_points(1);
    let first =
        k_means(&points, 3, 6, 100, &mut Xoshiro256StarStar::from_seed(9)).expect("valid data");
    let second =
        k_means(&points, 3, 6, 100, &mut Xoshiro256StarStar::from_seed(9)).expect("valid data");
    assert_eq!(first, second);
}

#[test]
fn refuses_more_centres_than_distinct_points() {
    let points = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0];
    let mut rng = Xoshiro256StarStar::from_seed(0);
    assert!(k_means(&points, 2, 2, 10, &mut rng).is_ok());
    assert!(matches!(
        k_means(&points, 2, 3, 10, &mut rng),
        Err(Error::InvalidSamples(_))
    ));
    assert!(matches!(
        k_means(&points, 2, 5, 10, &mut rng),
        Err(Error::InvalidSamples(_))
    ));
    assert!(k_means(&points, 2, 0, 10, &mut rng).is_err());
    assert!(k_means(&points[..3], 2, 1, 10, &mut rng).is_err());
}

#[test]
fn widths_follow_the_centre_spacing() {
    // Centres on a line at 0, 1 and 3.
    let centres = [0.0, 0.0, 1.0, 0.0, 3.0, 0.0];
    // Nearest neighbour: 1, 1, 2.
    assert_eq!(
        widths_from_spacing(&centres, 2, &[], 1, 1.0, 1e-3).expect("valid centres"),
        vec![1.0, 1.0, 2.0]
    );
    // Two nearest, averaged: (1 + 3) / 2, (1 + 2) / 2, (2 + 3) / 2; then × 0.5.
    assert_eq!(
        widths_from_spacing(&centres, 2, &[], 2, 0.5, 1e-3).expect("valid centres"),
        vec![1.0, 0.75, 1.25]
    );
    // More neighbours than exist are capped at k − 1.
    assert_eq!(
        widths_from_spacing(&centres, 2, &[], 10, 1.0, 1e-3).expect("valid centres"),
        vec![2.0, 1.5, 2.5]
    );
    // Duplicate centres get the minimum width, never zero.
    assert_eq!(
        widths_from_spacing(&[0.5, 0.5], 1, &[], 1, 1.0, 1e-3).expect("valid centres"),
        vec![1e-3, 1e-3]
    );
    // One centre: the RMS distance of the points, sqrt((1 + 9) / 2).
    let single = widths_from_spacing(&[0.0], 1, &[1.0, -3.0], 2, 1.0, 1e-3).expect("valid centres");
    assert_eq!(single, vec![5.0_f64.sqrt()]);
    assert!(widths_from_spacing(&centres, 0, &[], 1, 1.0, 1e-3).is_err());
    assert!(widths_from_spacing(&centres[..5], 2, &[], 1, 1.0, 1e-3).is_err());
    assert!(widths_from_spacing(&centres, 2, &[], 1, 0.0, 1e-3).is_err());
}
