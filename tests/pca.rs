//! PCA (src/model/pca/): the Gram path against exactly known low-rank data
//! and a brute-force covariance eigendecomposition, the randomised path
//! against the Gram path, and the input errors.

use nalgebra::{DMatrix, SymmetricEigen};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanbooth::model::pca::{InMemorySource, LowRankSource, Pca, PcaError, PcaMethod};

/// Sylvester Hadamard entry H[i][j] = (−1)^popcount(i & j) (n a power of two).
fn hadamard(i: usize, j: usize) -> f64 {
    if (i & j).count_ones().is_multiple_of(2) {
        1.0
    } else {
        -1.0
    }
}

/// Exactly rank-`r` data in f32: mean + Σ c_kr h_r with h_r Hadamard rows
/// (±1, orthogonal), c_kr integers × 2^-r and a dyadic mean, so every value
/// is exact in f32 and the centred data is exactly of rank ≤ r.
struct Exact {
    dim: usize,
    rows: Vec<Vec<f32>>,
    /// Orthonormal basis of the true span, D × r (columns h_r / √D).
    basis: DMatrix<f64>,
    /// Coefficients K × r (in units of h_r).
    coeffs: DMatrix<f64>,
}

fn exact_low_rank(k: usize, dim: usize, rank: usize, seed: u64) -> Exact {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mean: Vec<f64> = (0..dim)
        .map(|_| f64::from(rng.random_range(-64i32..64)) / 16.0)
        .collect();
    let hrows: Vec<usize> = (0..rank).map(|r| 3 * r + 1).collect();
    let coeffs = DMatrix::from_fn(k, rank, |_, r| {
        f64::from(rng.random_range(-16i32..=16)) * 0.5f64.powi(r as i32)
    });
    let rows = (0..k)
        .map(|i| {
            (0..dim)
                .map(|j| {
                    let v = mean[j]
                        + (0..rank)
                            .map(|r| coeffs[(i, r)] * hadamard(hrows[r], j))
                            .sum::<f64>();
                    assert_eq!(v as f32 as f64, v, "test data must be exact in f32");
                    v as f32
                })
                .collect()
        })
        .collect();
    let basis = DMatrix::from_fn(dim, rank, |j, r| {
        hadamard(hrows[r], j) / (dim as f64).sqrt()
    });
    Exact {
        dim,
        rows,
        basis,
        coeffs,
    }
}

fn components_matrix(pca: &Pca) -> DMatrix<f64> {
    DMatrix::from_column_slice(pca.dim(), pca.n_components(), pca.components())
}

#[test]
fn gram_recovers_an_exact_low_rank_subspace_and_its_variances() {
    let (k, rank) = (60, 5);
    let data = exact_low_rank(k, 512, rank, 11);
    let mut src = InMemorySource::from_rows(&data.rows).unwrap();
    // Ask for more than the rank: only the 5 real components come back.
    let pca = Pca::fit(&mut src, 10).unwrap();
    assert_eq!(pca.n_components(), rank);
    assert_eq!(pca.dim(), data.dim);
    assert_eq!(pca.instances(), k);

    let e = components_matrix(&pca);
    // Orthonormal columns.
    let gram = e.transpose() * &e;
    assert!((gram - DMatrix::identity(rank, rank)).amax() < 1e-12);
    // Principal angles: sin of the largest is the spectral norm of the part of
    // E outside the true span, bounded by its Frobenius norm.
    let outside = &e - &data.basis * (data.basis.transpose() * &e);
    let sin_max = outside.norm();
    assert!(sin_max < 1e-10, "largest principal angle sin = {sin_max:e}");

    // True variances: the sample covariance of the coefficients, scaled by
    // ‖h_r‖² = D (the h_r are orthogonal), has the same eigenvalues.
    let mean_c = data.coeffs.row_mean();
    let centred = DMatrix::from_fn(k, rank, |i, r| data.coeffs[(i, r)] - mean_c[r]);
    let cov = (centred.transpose() * &centred) * (data.dim as f64 / (k - 1) as f64);
    let mut truth: Vec<f64> = SymmetricEigen::new(cov)
        .eigenvalues
        .iter()
        .copied()
        .collect();
    truth.sort_by(|a, b| b.total_cmp(a));
    for (got, want) in pca.variances().iter().zip(&truth) {
        assert!(
            (got - want).abs() < 1e-10 * want,
            "variance {got} vs {want}"
        );
    }
    // Exactly rank 5: the components explain all the variance.
    let explained: f64 = pca.explained_variance_ratio().iter().sum();
    assert!((explained - 1.0).abs() < 1e-12, "explained {explained}");
}

#[test]
fn projection_after_synthesis_is_the_identity_on_the_span() {
    let data = exact_low_rank(40, 256, 4, 5);
    let mut src = InMemorySource::from_rows(&data.rows).unwrap();
    let pca = Pca::fit(&mut src, 4).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..10 {
        let chi: Vec<f64> = (0..4).map(|_| rng.random_range(-3.0..3.0)).collect();
        let back = pca.project(&pca.synthesize(&chi).unwrap()).unwrap();
        for (a, b) in chi.iter().zip(&back) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        // The same in standard deviations.
        let beta = pca.to_std_units(&chi);
        let back = pca
            .project_std(&pca.synthesize_std(&beta).unwrap())
            .unwrap();
        for (a, b) in beta.iter().zip(&back) {
            assert!((a - b).abs() < 1e-9, "β {a} vs {b}");
        }
    }
    // Every instance lies in the span: synthesis of its projection rebuilds it.
    for row in &data.rows {
        let x: Vec<f64> = row.iter().map(|&v| f64::from(v)).collect();
        let rebuilt = pca.synthesize(&pca.project(&x).unwrap()).unwrap();
        let err = x
            .iter()
            .zip(&rebuilt)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "rebuild error {err:e}");
    }
    // β = χ / σ.
    let chi = [1.0, -2.0, 0.5, 0.0];
    let beta = pca.to_std_units(&chi);
    for i in 0..4 {
        assert!((beta[i] * pca.variances()[i].sqrt() - chi[i]).abs() < 1e-12);
    }
}

#[test]
fn gram_matches_a_brute_force_covariance_eigendecomposition() {
    let (k, d) = (20, 30);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let rows: Vec<Vec<f32>> = (0..k)
        .map(|_| {
            (0..d)
                .map(|j| rng.random_range(-1.0f32..1.0) * (1.0 + j as f32 * 0.2))
                .collect()
        })
        .collect();
    let x = DMatrix::from_fn(k, d, |i, j| f64::from(rows[i][j]));
    let mu = x.row_mean();
    let xc = DMatrix::from_fn(k, d, |i, j| x[(i, j)] - mu[j]);
    let cov = (xc.transpose() * &xc) / (k - 1) as f64;
    let oracle = SymmetricEigen::new(cov.clone());
    let mut order: Vec<usize> = (0..d).collect();
    order.sort_by(|&a, &b| oracle.eigenvalues[b].total_cmp(&oracle.eigenvalues[a]));

    let pca = Pca::fit(&mut InMemorySource::from_rows(&rows).unwrap(), 10).unwrap();
    assert_eq!(pca.n_components(), 10);
    for (j, m) in pca.mean().iter().enumerate() {
        assert!((m - mu[j]).abs() < 1e-14);
    }
    assert!((pca.total_variance() - cov.trace()).abs() < 1e-12 * cov.trace());
    for (i, &o) in order.iter().enumerate().take(10) {
        let want = oracle.eigenvalues[o];
        let got = pca.variances()[i];
        assert!(
            (got - want).abs() < 1e-10 * want,
            "variance {i}: {got} vs {want}"
        );
        let dot: f64 = pca
            .component(i)
            .iter()
            .zip(oracle.eigenvectors.column(o).iter())
            .map(|(a, b)| a * b)
            .sum();
        assert!(
            (dot.abs() - 1.0).abs() < 1e-9,
            "component {i}: |dot| = {}",
            dot.abs()
        );
    }
}

#[test]
fn randomized_matches_gram_on_the_leading_components() {
    let std_devs: Vec<f64> = (0..40).map(|i| 0.7f64.powi(i)).collect();
    let mut src = LowRankSource::new(300, 2000, &std_devs, 1e-4, 21).unwrap();
    let gram = Pca::fit(&mut src, 10).unwrap();
    let rand = Pca::fit_randomized(&mut src, 10, 10, 2, 7).unwrap();
    assert_eq!(rand.n_components(), 10);
    for (a, b) in gram.mean().iter().zip(rand.mean()) {
        assert!((a - b).abs() < 1e-12);
    }
    let rel_total = (gram.total_variance() - rand.total_variance()).abs() / gram.total_variance();
    assert!(rel_total < 1e-12, "total variance {rel_total:e}");
    for i in 0..10 {
        let (g, r) = (gram.variances()[i], rand.variances()[i]);
        let rel = (g - r).abs() / g;
        assert!(rel < 1e-6, "variance {i}: relative error {rel:e}");
        let dot: f64 = gram
            .component(i)
            .iter()
            .zip(rand.component(i))
            .map(|(a, b)| a * b)
            .sum();
        assert!(dot > 1.0 - 1e-6, "component {i}: dot {dot}");
    }
    // The sample variances follow the generating spectrum (sampling error of
    // 300 instances: a few tens of percent at most).
    for (i, s) in std_devs.iter().enumerate().take(5) {
        let ratio = gram.variances()[i] / s.powi(2);
        assert!(
            (0.7..1.4).contains(&ratio),
            "variance {i} / truth = {ratio}"
        );
    }
}

#[test]
fn randomized_without_power_iterations_is_less_accurate_but_close() {
    // Pins that the power iterations do something: with q = 0 the leading
    // variances are within 20 %, and q = 2 is at least 10× closer to Gram.
    let std_devs: Vec<f64> = (0..40).map(|i| 0.8f64.powi(i)).collect();
    let mut src = LowRankSource::new(200, 1000, &std_devs, 1e-3, 4).unwrap();
    let gram = Pca::fit(&mut src, 5).unwrap();
    let mut err = |q| {
        let p = Pca::fit_randomized(&mut src, 5, 5, q, 1).unwrap();
        (0..5)
            .map(|i| (p.variances()[i] - gram.variances()[i]).abs() / gram.variances()[i])
            .fold(0.0, f64::max)
    };
    let (e0, e2) = (err(0), err(2));
    assert!(e0 < 0.2, "q = 0: {e0:e}");
    assert!(
        e2 < e0 / 10.0,
        "q = 2 ({e2:e}) should beat q = 0 ({e0:e}) tenfold"
    );
}

#[test]
fn the_chooser_takes_gram_for_few_instances_and_randomized_for_many() {
    assert_eq!(PcaMethod::choose(1000, 120_000, 0), PcaMethod::Gram);
    assert!(matches!(
        PcaMethod::choose(10_000, 120_000, 0),
        PcaMethod::Randomized(_)
    ));
    let mut src = LowRankSource::new(50, 100, &[1.0, 0.5], 0.01, 2).unwrap();
    let (pca, method) = Pca::fit_auto(&mut src, 2, 0).unwrap();
    assert_eq!(method, PcaMethod::Gram);
    assert_eq!(pca.n_components(), 2);
}

#[test]
fn fewer_than_two_instances_is_refused() {
    let mut src = InMemorySource::from_rows(&[vec![1.0f32, 2.0]]).unwrap();
    let err = Pca::fit(&mut src, 1).unwrap_err();
    assert!(matches!(err, PcaError::TooFewInstances { found: 1 }));
    assert_eq!(err.to_string(), "PCA needs at least 2 instances, got 1");
    let err = Pca::fit_randomized(&mut src, 1, 5, 2, 0).unwrap_err();
    assert!(matches!(err, PcaError::TooFewInstances { found: 1 }));
}

#[test]
fn a_dimension_mismatch_names_the_instance() {
    let rows = vec![vec![0.0f32; 5], vec![1.0; 5], vec![2.0; 4]];
    let err = InMemorySource::from_rows(&rows).unwrap_err();
    assert_eq!(
        err.to_string(),
        "instance 2: dimension 4, expected 5 (the first instance's)"
    );
    let err = InMemorySource::new(5, vec![0.0; 12]).unwrap_err();
    assert!(err.to_string().contains("length 12"), "{err}");
}

#[test]
fn nan_input_names_the_instance_and_feature() {
    let mut rows = vec![vec![0.5f32; 6]; 5];
    rows[3][1] = f32::NAN;
    rows[4][2] = f32::INFINITY;
    let mut src = InMemorySource::from_rows(&rows).unwrap();
    for err in [
        Pca::fit(&mut src, 2).unwrap_err(),
        Pca::fit_randomized(&mut src, 2, 2, 1, 0).unwrap_err(),
    ] {
        assert!(
            matches!(
                err,
                PcaError::NonFinite {
                    instance: 3,
                    feature: 1,
                    ..
                }
            ),
            "{err:?}"
        );
        assert_eq!(
            err.to_string(),
            "instance 3: feature 1 is NaN (expected a finite number)"
        );
    }
}

#[test]
fn wrong_lengths_for_synthesis_and_projection_are_errors() {
    let data = exact_low_rank(10, 64, 2, 1);
    let pca = Pca::fit(&mut InMemorySource::from_rows(&data.rows).unwrap(), 2).unwrap();
    let err = pca.project(&[0.0; 63]).unwrap_err();
    assert_eq!(
        err.to_string(),
        "projected instance: length 63, expected 64"
    );
    let err = pca.synthesize(&[0.0; 3]).unwrap_err();
    assert!(err.to_string().contains("length 3, expected 2"), "{err}");
    // Shorter coefficient vectors leave the remaining components at 0.
    assert_eq!(pca.synthesize(&[]).unwrap(), pca.mean());
}

#[test]
fn from_parts_round_trips_and_refuses_inconsistent_parts() {
    let data = exact_low_rank(12, 32, 3, 8);
    let pca = Pca::fit(&mut InMemorySource::from_rows(&data.rows).unwrap(), 3).unwrap();
    let back = Pca::from_parts(
        pca.mean().to_vec(),
        pca.components().to_vec(),
        pca.variances().to_vec(),
        pca.total_variance(),
        pca.instances(),
    )
    .unwrap();
    assert!(back == pca, "from_parts changed the PCA");
    let err = Pca::from_parts(vec![0.0; 32], vec![0.0; 31], vec![1.0], 1.0, 2).unwrap_err();
    assert!(err.to_string().contains("`components`"), "{err}");
    let err = Pca::from_parts(vec![0.0; 2], vec![0.0; 4], vec![1.0, 2.0], 3.0, 2).unwrap_err();
    assert!(err.to_string().contains("`variances`"), "{err}");
}
