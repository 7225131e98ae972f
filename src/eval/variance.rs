//! Variance of posed vs pose-normalised data (paper §3.3: 15.56 vs 7.27,
//! ratio 0.47).
//!
//! **Common basis.** Both data sets are meshes of the template's topology,
//! so both live in the same space: the stacked body vertex coordinates
//! `[x_0, y_0, z_0, …]` (R^{3N}, world metres) — the vertex encoding's
//! space. *Posed* = the instances as given (vertex encoding); *normalised* =
//! the same instances un-posed into the canonical pose by the global
//! encoding (its features are canonical vertex positions, the paper's
//! Fig. 1 right). The total variance of a set is the trace of its sample
//! covariance, Σ_d Var(x_d) (÷ (K − 1)), in m². It does not depend on which
//! orthonormal basis of R^{3N} the data are written in (e.g. a PCA basis of
//! the union), so the standard basis is as common as any.
//! `per_vertex_mm2` = total / N × 10⁶: the mean squared distance (mm²) of a
//! vertex from its mean position.
//!
//! Two extra figures: the local encoding decoded into the canonical pose
//! (also normalised, with the instance's own bone lengths) and, for each
//! set, the totals after removing each instance's centroid (translation).

use super::context::EvalContext;
use super::data::Dataset;
use super::output::{Csv, cell};
use super::plot::{Chart, Mark, Series};
use super::{EvalError, Progress, bad};
use crate::model::encoding::{Encoding, PoseTarget};
use crate::model::pca::{InMemorySource, Pca};
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Total variance of one data set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetVariance {
    /// Which set (`posed`, `normalised_global`, `normalised_local`).
    pub name: String,
    /// Trace of the sample covariance in the common basis (m²).
    pub total_m2: f64,
    /// `total_m2` / N × 10⁶: mean squared vertex deviation (mm²).
    pub per_vertex_mm2: f64,
    /// The same after removing each instance's centroid (m²).
    pub centred_total_m2: f64,
    /// Variance of each principal component (m², largest first).
    pub spectrum_m2: Vec<f64>,
}

/// The result of [`variance`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VarianceReport {
    /// Where the instances came from.
    pub data: String,
    /// Instance count.
    pub instances: usize,
    /// The common basis, in words.
    pub basis: String,
    /// Posed, normalised (global), normalised (local).
    pub sets: Vec<SetVariance>,
    /// normalised (global) / posed total variance.
    pub ratio: f64,
    /// normalised (local) / posed total variance.
    pub ratio_local: f64,
    /// The same ratio with centroids removed.
    pub ratio_centred: f64,
    /// Wall time (s).
    pub seconds: f64,
}

impl VarianceReport {
    /// The table: one row per set.
    pub fn to_csv(&self) -> Csv {
        let mut csv = Csv::new(&["set", "total_m2", "per_vertex_mm2", "centred_total_m2"]);
        for s in &self.sets {
            csv.push(vec![
                s.name.clone(),
                cell(s.total_m2),
                cell(s.per_vertex_mm2),
                cell(s.centred_total_m2),
            ]);
        }
        csv
    }

    /// The plot: each set's variance per principal component (mm² per
    /// vertex, i.e. ÷ N × 10⁶), the first 30 components.
    pub fn chart(&self) -> Chart {
        Chart {
            title: format!(
                "Variance per component: posed vs pose-normalised ({} instances; ratio {:.2})",
                self.instances, self.ratio
            ),
            x_label: "principal component".into(),
            y_label: "variance per vertex (mm²)".into(),
            series: self
                .sets
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let scale = s.per_vertex_mm2 / s.total_m2.max(f64::MIN_POSITIVE);
                    Series {
                        name: s.name.clone(),
                        points: s
                            .spectrum_m2
                            .iter()
                            .take(30)
                            .enumerate()
                            .map(|(m, v)| ((m + 1) as f64, v * scale))
                            .collect(),
                        mark: Mark::LinePoints,
                        color: i,
                        radius: 2,
                    }
                })
                .collect(),
        }
    }
}

/// Trace of the sample covariance of `rows` (each of length D; ÷ (K − 1)).
pub fn total_variance(rows: &[Vec<f64>]) -> f64 {
    let k = rows.len();
    let Some(first) = rows.first() else {
        return 0.0;
    };
    if k < 2 {
        return 0.0;
    }
    let d = first.len();
    let mut mean = vec![0.0; d];
    for r in rows {
        for (m, x) in mean.iter_mut().zip(r) {
            *m += x;
        }
    }
    mean.iter_mut().for_each(|m| *m /= k as f64);
    let ss: f64 = rows
        .iter()
        .map(|r| {
            r.iter()
                .zip(&mean)
                .map(|(x, m)| (x - m) * (x - m))
                .sum::<f64>()
        })
        .sum();
    ss / (k - 1) as f64
}

/// Stacked coordinates of positions (m).
fn stack(p: &[Vec3]) -> Vec<f64> {
    p.iter()
        .flat_map(|v| [f64::from(v.x), f64::from(v.y), f64::from(v.z)])
        .collect()
}

/// Stacked coordinates with the centroid removed.
fn centred(x: &[f64]) -> Vec<f64> {
    let n = (x.len() / 3).max(1) as f64;
    let mut c = [0.0; 3];
    for v in x.chunks_exact(3) {
        for (ca, va) in c.iter_mut().zip(v) {
            *ca += va;
        }
    }
    x.chunks_exact(3)
        .flat_map(|v| [v[0] - c[0] / n, v[1] - c[1] / n, v[2] - c[2] / n])
        .collect()
}

fn set_variance(name: &str, rows: Vec<Vec<f64>>) -> Result<SetVariance, EvalError> {
    let n_vertices = rows.first().map_or(1, |r| r.len() / 3).max(1);
    let total_m2 = total_variance(&rows);
    let centred_rows: Vec<Vec<f64>> = rows.iter().map(|r| centred(r)).collect();
    let centred_total_m2 = total_variance(&centred_rows);
    let mut source = InMemorySource::from_rows_f64(&rows)?;
    let pca = Pca::fit(&mut source, rows.len())?;
    Ok(SetVariance {
        name: name.into(),
        total_m2,
        per_vertex_mm2: total_m2 / n_vertices as f64 * 1e6,
        centred_total_m2,
        spectrum_m2: pca.variances().to_vec(),
    })
}

/// Measures the variances (module docs) of `data`.
pub fn variance(
    ctx: &EvalContext,
    data: &Dataset,
    progress: Progress<'_>,
) -> Result<VarianceReport, EvalError> {
    let t0 = std::time::Instant::now();
    if data.len() < 2 {
        return Err(bad(
            data.source.clone(),
            "instances",
            "expected at least 2 instances for a variance",
        ));
    }
    let posed: Vec<Vec<f64>> = data.bodies.iter().map(|b| stack(b)).collect();
    let global: Vec<Vec<f64>> = data
        .bodies
        .par_iter()
        .map(|b| Ok(ctx.global.encode(b)?.features))
        .collect::<Result<_, EvalError>>()?;
    let local: Vec<Vec<f64>> = data
        .bodies
        .par_iter()
        .map(|b| {
            let e = ctx.local.encode(b)?;
            Ok(stack(
                &ctx.local.decode(&e.features, PoseTarget::Canonical)?,
            ))
        })
        .collect::<Result<_, EvalError>>()?;
    progress(&format!(
        "eval variance: {} instances normalised ({:.1} s)",
        data.len(),
        t0.elapsed().as_secs_f64()
    ));
    let sets = vec![
        set_variance("posed", posed)?,
        set_variance("normalised_global", global)?,
        set_variance("normalised_local", local)?,
    ];
    let ratio = sets[1].total_m2 / sets[0].total_m2;
    let ratio_local = sets[2].total_m2 / sets[0].total_m2;
    let ratio_centred = sets[1].centred_total_m2 / sets[0].centred_total_m2;
    Ok(VarianceReport {
        data: data.source.clone(),
        instances: data.len(),
        basis: "stacked body vertex coordinates [x0, y0, z0, ...] (R^3N, world metres); posed = as given, normalised = global encoding (canonical pose); total variance = trace of the sample covariance (/(K-1)), m^2".into(),
        sets,
        ratio,
        ratio_local,
        ratio_centred,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn total_variance_matches_a_hand_computation() {
        // Two coordinates: (0, 0), (2, 4), (4, 2): means (2, 2),
        // variances (8/2, 8/2) = 4 + 4.
        let rows = vec![vec![0.0, 0.0], vec![2.0, 4.0], vec![4.0, 2.0]];
        assert!((total_variance(&rows) - 8.0).abs() < 1e-12);
        assert_eq!(total_variance(&rows[..1]), 0.0);
    }

    #[test]
    fn centring_removes_a_translation() {
        let a = centred(&[1.0, 2.0, 3.0, 3.0, 2.0, 1.0]);
        assert_eq!(a, vec![-1.0, 0.0, 1.0, 1.0, 0.0, -1.0]);
    }
}
