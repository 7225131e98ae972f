//! Clustering instances for sizes (paper §4.1): a PCA of the local encoding
//! (the pose-invariant model) over all instances; the first eigenvector's
//! coefficient range [min, max] of the instances is cut into k equal
//! intervals and their centres c_r are the representatives, synthesised as
//! μ + c_r e_0 and decoded in the canonical pose. Every instance goes to the
//! nearest representative in coefficient space — with representatives on
//! the first axis that is the nearest c_r to its first coefficient, since
//! the other coordinates add the same amount to every distance.
//!
//! Measurements (mm), on canonical decodes (the representative's, and each
//! member's own local-encoding canonical decode): stature (vertical extent of
//! the body), and `measure::girth`'s waist (omphalion) and buttock girths.
//! The girths need the template's full mesh (joint cubes): it is rebuilt
//! from the body vertices by [`EvalContext::full_from_body`].

use super::context::{EncodingKind, EvalContext};
use super::data::Dataset;
use super::generalization::{encode_all, fit_pca};
use super::output::{Csv, cell};
use super::plot::{Chart, Mark, Series};
use super::{EvalError, Progress, bad};
use crate::measure::girth::{buttock_girth, waist_girth};
use crate::model::encoding::{Encoding, PoseTarget};
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Stature and girths of a body (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measurements {
    /// Vertical extent of the body vertices (mm).
    pub stature_mm: f64,
    /// Waist circumference at the omphalion (mm).
    pub waist_mm: f64,
    /// Buttock circumference (mm).
    pub buttock_mm: f64,
}

/// One cluster.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cluster {
    /// Index (by increasing first coefficient).
    pub index: usize,
    /// The representative's first coefficient (feature units: m × weight).
    pub coefficient: f64,
    /// The same in standard deviations of the first component.
    pub coefficient_sd: f64,
    /// Member count.
    pub size: usize,
    /// The representative's measurements.
    pub representative: Measurements,
    /// Mean of the members' measurements (`None` for an empty cluster).
    pub members_mean: Option<Measurements>,
    /// Standard deviation of the members' measurements (`None` below 2).
    pub members_sd: Option<Measurements>,
    /// Member instance indices.
    pub members: Vec<usize>,
}

/// The result of [`clustering`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClusteringReport {
    /// Where the instances came from.
    pub data: String,
    /// Instance count.
    pub instances: usize,
    /// The first component's share of the total variance.
    pub first_component_share: f64,
    /// Clusters by increasing first coefficient.
    pub clusters: Vec<Cluster>,
    /// Every instance's first coefficient (SDs) and measurements.
    pub instance_coefficients_sd: Vec<f64>,
    /// Every instance's measurements (canonical decode).
    pub instance_measurements: Vec<Measurements>,
    /// Wall time (s).
    pub seconds: f64,
}

impl ClusteringReport {
    /// The table: one row per cluster.
    pub fn to_csv(&self) -> Csv {
        let mut csv = Csv::new(&[
            "cluster",
            "coefficient_sd",
            "size",
            "rep_stature_mm",
            "rep_waist_mm",
            "rep_buttock_mm",
            "mean_stature_mm",
            "mean_waist_mm",
            "mean_buttock_mm",
        ]);
        for c in &self.clusters {
            let m = c.members_mean;
            csv.push(vec![
                c.index.to_string(),
                cell(c.coefficient_sd),
                c.size.to_string(),
                cell(c.representative.stature_mm),
                cell(c.representative.waist_mm),
                cell(c.representative.buttock_mm),
                cell(m.map_or(f64::NAN, |m| m.stature_mm)),
                cell(m.map_or(f64::NAN, |m| m.waist_mm)),
                cell(m.map_or(f64::NAN, |m| m.buttock_mm)),
            ]);
        }
        csv
    }

    /// The plot: stature against the first coefficient, instances coloured
    /// by cluster, representatives as large points.
    pub fn chart(&self) -> Chart {
        let mut series = Vec::new();
        for c in &self.clusters {
            series.push(Series {
                name: format!("cluster {} ({} people)", c.index, c.size),
                points: c
                    .members
                    .iter()
                    .filter_map(|&i| {
                        Some((
                            *self.instance_coefficients_sd.get(i)?,
                            self.instance_measurements.get(i)?.stature_mm,
                        ))
                    })
                    .collect(),
                mark: Mark::Points,
                color: c.index,
                radius: 3,
            });
        }
        series.push(Series {
            name: "representatives".into(),
            points: self
                .clusters
                .iter()
                .map(|c| (c.coefficient_sd, c.representative.stature_mm))
                .collect(),
            mark: Mark::LinePoints,
            color: 7,
            radius: 7,
        });
        Chart {
            title: format!(
                "Clusters along the first eigenvector ({} instances)",
                self.instances
            ),
            x_label: "first coefficient (standard deviations)".into(),
            y_label: "stature of the canonical decode (mm)".into(),
            series,
        }
    }
}

/// Measures a body (body vertices, canonical pose, m).
pub fn measure(ctx: &EvalContext, body: &[Vec3]) -> Result<Measurements, EvalError> {
    let (lo, hi) = body
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    let full = ctx.full_from_body(body)?;
    let template = ctx.template();
    Ok(Measurements {
        stature_mm: f64::from(hi - lo) * 1e3,
        waist_mm: waist_girth(template, &full)?.girth * 1e3,
        buttock_mm: buttock_girth(template, &full)?.girth * 1e3,
    })
}

fn mean_sd(ms: &[Measurements]) -> (Option<Measurements>, Option<Measurements>) {
    if ms.is_empty() {
        return (None, None);
    }
    let n = ms.len() as f64;
    let f = |g: fn(&Measurements) -> f64| -> (f64, f64) {
        let m = ms.iter().map(g).sum::<f64>() / n;
        let v = ms.iter().map(|x| (g(x) - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        (m, v.sqrt())
    };
    let (s, w, b) = (f(|m| m.stature_mm), f(|m| m.waist_mm), f(|m| m.buttock_mm));
    let mean = Measurements {
        stature_mm: s.0,
        waist_mm: w.0,
        buttock_mm: b.0,
    };
    let sd = (ms.len() >= 2).then_some(Measurements {
        stature_mm: s.1,
        waist_mm: w.1,
        buttock_mm: b.1,
    });
    (Some(mean), sd)
}

/// The representatives' first coefficients: centres of `k` equal intervals
/// of [lo, hi].
pub fn equidistant_centres(lo: f64, hi: f64, k: usize) -> Vec<f64> {
    (0..k)
        .map(|r| lo + (r as f64 + 0.5) * (hi - lo) / k as f64)
        .collect()
}

/// The index of the centre nearest to `x` (ties: the lower).
pub fn nearest_centre(centres: &[f64], x: f64) -> usize {
    let mut best = 0;
    for (r, c) in centres.iter().enumerate() {
        if (x - c).abs() < (x - centres[best]).abs() {
            best = r;
        }
    }
    best
}

/// Clusters `data` into `k` sizes (module docs).
pub fn clustering(
    ctx: &EvalContext,
    data: &Dataset,
    k: usize,
    progress: Progress<'_>,
) -> Result<ClusteringReport, EvalError> {
    let t0 = std::time::Instant::now();
    if k == 0 || data.len() < 2 {
        return Err(bad(
            data.source.clone(),
            "clusters",
            format!(
                "{k} clusters of {} instances: expected at least 1 cluster and 2 instances",
                data.len()
            ),
        ));
    }
    let encoded = encode_all(ctx, EncodingKind::Local, &data.bodies)?;
    let rows: Vec<usize> = (0..data.len()).collect();
    let pca = fit_pca(&encoded, &rows, 1)?;
    let sd0 = pca.variances().first().copied().unwrap_or(0.0).sqrt();
    if pca.n_components() == 0 || sd0 <= 0.0 {
        return Err(bad(
            data.source.clone(),
            "instances",
            "the instances do not vary (no first component)",
        ));
    }
    let coeffs: Vec<f64> = encoded
        .iter()
        .map(|e| Ok(pca.project(&e.features)?[0]))
        .collect::<Result<_, EvalError>>()?;
    let lo = coeffs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = coeffs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let centres = equidistant_centres(lo, hi, k);
    let instance_measurements: Vec<Measurements> = encoded
        .par_iter()
        .map(|e| {
            let body = ctx.local.decode(&e.features, PoseTarget::Canonical)?;
            measure(ctx, &body)
        })
        .collect::<Result<_, EvalError>>()?;
    progress(&format!(
        "eval clustering: {} instances measured ({:.1} s)",
        data.len(),
        t0.elapsed().as_secs_f64()
    ));
    let mut members = vec![Vec::new(); k];
    for (i, &c) in coeffs.iter().enumerate() {
        members[nearest_centre(&centres, c)].push(i);
    }
    let clusters = centres
        .iter()
        .zip(members)
        .enumerate()
        .map(|(r, (&c, members))| {
            let rep = ctx
                .local
                .decode(&pca.synthesize(&[c])?, PoseTarget::Canonical)?;
            let ms: Vec<Measurements> = members
                .iter()
                .filter_map(|&i| instance_measurements.get(i).copied())
                .collect();
            let (members_mean, members_sd) = mean_sd(&ms);
            Ok(Cluster {
                index: r,
                coefficient: c,
                coefficient_sd: c / sd0,
                size: members.len(),
                representative: measure(ctx, &rep)?,
                members_mean,
                members_sd,
                members,
            })
        })
        .collect::<Result<Vec<_>, EvalError>>()?;
    Ok(ClusteringReport {
        data: data.source.clone(),
        instances: data.len(),
        first_component_share: pca
            .explained_variance_ratio()
            .first()
            .copied()
            .unwrap_or(0.0),
        clusters,
        instance_coefficients_sd: coeffs.iter().map(|c| c / sd0).collect(),
        instance_measurements,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centres_are_equidistant_and_assignment_is_nearest() {
        let c = equidistant_centres(0.0, 10.0, 5);
        assert_eq!(c, vec![1.0, 3.0, 5.0, 7.0, 9.0]);
        assert_eq!(nearest_centre(&c, 0.0), 0);
        assert_eq!(nearest_centre(&c, 10.0), 4);
        assert_eq!(nearest_centre(&c, 4.1), 2);
        assert_eq!(nearest_centre(&c, 2.0), 0, "ties go to the lower centre");
    }
}
