//! Pose invariance of the local encoding (paper §3.3, Fig. 6 right): one
//! person in several poses — ground truth posed by MakeHuman's 163-bone
//! `default` rig with dual-quaternion skinning, so the model's 31-bone LBS
//! skeleton cannot invert the pose exactly — each encoded with the local
//! encoding and decoded into one common pose. In theory the decoded meshes
//! are identical; the figure is the mean per-vertex distance (mm) between
//! them, over every pair of poses.
//!
//! Common pose: the canonical pose (`PoseTarget::Canonical`: every local
//! rotation the identity, root head at the template's, each decode with its
//! own bone offsets). A second figure decodes every pose into the first
//! pose's local rotations and root head (`PoseTarget::Pose`).
//!
//! Where the error sits: each body vertex belongs to the cmu_mb bone of its
//! largest skin weight; the report gives the mean and max per bone and the
//! bone's share of the summed error.

use super::context::EvalContext;
use super::output::{Csv, cell};
use super::plot::{Chart, Mark, Series};
use super::{EvalError, Progress, bad};
use crate::body::pose::{PoseParams, PoseVariation};
use crate::model::encoding::{Encoding, PoseTarget};
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Options of [`pose_invariance`].
#[derive(Debug, Clone, PartialEq)]
pub struct PoseInvarianceOptions {
    /// Which person of the context's population.
    pub person: usize,
    /// How many poses (the paper: 4).
    pub poses: usize,
    /// Seed of `PoseVariation::default().sample_set`.
    pub pose_seed: u64,
}

impl Default for PoseInvarianceOptions {
    fn default() -> Self {
        PoseInvarianceOptions {
            person: 0,
            poses: 4,
            pose_seed: 99,
        }
    }
}

/// Error of one region (the vertices whose heaviest bone is `bone`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionError {
    /// Bone name (cmu_mb).
    pub bone: String,
    /// Vertices in the region.
    pub vertices: usize,
    /// Mean per-vertex error (mm).
    pub mean_mm: f64,
    /// Largest per-vertex error (mm).
    pub max_mm: f64,
    /// The region's share of the summed per-vertex error (0…1).
    pub share: f64,
}

/// The result of [`pose_invariance`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseInvarianceReport {
    /// The person's index and population seed.
    pub person: usize,
    /// Population seed.
    pub population_seed: u64,
    /// The poses (degrees).
    pub poses: Vec<PoseParams>,
    /// Mean per-vertex distance (mm) between the canonical decodes, over
    /// every pair of poses.
    pub mean_mm: f64,
    /// Largest per-vertex (pair-averaged) distance (mm).
    pub max_mm: f64,
    /// Fraction of vertices whose distance is below 1 mm.
    pub fraction_below_1mm: f64,
    /// Mean per pair `(a, b, mm)`.
    pub pairs: Vec<(usize, usize, f64)>,
    /// The same mean when decoding into the first pose's local rotations.
    pub mean_mm_first_pose: f64,
    /// Per-vertex error (mm), pair-averaged, canonical target.
    pub per_vertex_mm: Vec<f64>,
    /// Regions by decreasing mean error.
    pub regions: Vec<RegionError>,
    /// Wall time (s).
    pub seconds: f64,
}

impl PoseInvarianceReport {
    /// The table: one row per region.
    pub fn to_csv(&self) -> Csv {
        let mut csv = Csv::new(&["bone", "vertices", "mean_mm", "max_mm", "share"]);
        for r in &self.regions {
            csv.push(vec![
                r.bone.clone(),
                r.vertices.to_string(),
                cell(r.mean_mm),
                cell(r.max_mm),
                cell(r.share),
            ]);
        }
        csv
    }

    /// The plot: cumulative distribution of the per-vertex error.
    pub fn chart(&self) -> Chart {
        let mut e = self.per_vertex_mm.clone();
        e.sort_by(f64::total_cmp);
        let n = e.len().max(1) as f64;
        let step = (e.len() / 400).max(1);
        let mut points: Vec<(f64, f64)> = e
            .iter()
            .enumerate()
            .step_by(step)
            .map(|(i, &x)| (x, (i + 1) as f64 / n))
            .collect();
        if let Some(&last) = e.last() {
            points.push((last, 1.0));
        }
        Chart {
            title: format!(
                "Pose invariance (local encoding, {} poses): mean {:.2} mm",
                self.poses.len(),
                self.mean_mm
            ),
            x_label: "per-vertex distance between canonical decodes (mm)".into(),
            y_label: "fraction of vertices".into(),
            series: vec![Series {
                name: "cumulative fraction".into(),
                points,
                mark: Mark::Line,
                color: 0,
                radius: 1,
            }],
        }
    }
}

/// Mean over all pairs of per-vertex distances (mm), per vertex, and the
/// per-pair means.
fn pairwise(meshes: &[Vec<Vec3>]) -> (Vec<f64>, Vec<(usize, usize, f64)>) {
    let n = meshes.first().map_or(0, Vec::len);
    let mut per_vertex = vec![0.0; n];
    let mut pairs = Vec::new();
    for (a, mesh_a) in meshes.iter().enumerate() {
        for (b, mesh_b) in meshes.iter().enumerate().skip(a + 1) {
            let mut sum = 0.0;
            for ((acc, p), q) in per_vertex.iter_mut().zip(mesh_a).zip(mesh_b) {
                let d = (p.as_dvec3() - q.as_dvec3()).length() * 1e3;
                *acc += d;
                sum += d;
            }
            pairs.push((a, b, sum / n.max(1) as f64));
        }
    }
    let count = pairs.len().max(1) as f64;
    per_vertex.iter_mut().for_each(|d| *d /= count);
    (per_vertex, pairs)
}

/// Runs the experiment (module docs).
pub fn pose_invariance(
    ctx: &EvalContext,
    options: &PoseInvarianceOptions,
    progress: Progress<'_>,
) -> Result<PoseInvarianceReport, EvalError> {
    let t0 = std::time::Instant::now();
    if options.poses < 2 {
        return Err(bad("options", "poses", "expected at least 2 poses"));
    }
    let poses = PoseVariation::default().sample_set(options.pose_seed, options.poses);
    let bodies: Vec<Vec<Vec3>> = poses
        .par_iter()
        .map(|p| Ok(ctx.people.person(options.person, Some(*p))?.mesh.positions))
        .collect::<Result<_, EvalError>>()?;
    let encoded = bodies
        .par_iter()
        .map(|b| ctx.local.encode(b))
        .collect::<Result<Vec<_>, _>>()?;
    let canonical = encoded
        .iter()
        .map(|e| ctx.local.decode(&e.features, PoseTarget::Canonical))
        .collect::<Result<Vec<_>, _>>()?;
    let first_pose = encoded
        .first()
        .and_then(|e| e.pose.as_ref())
        .map(|p| p.pose.clone())
        .ok_or_else(|| bad("pose invariance", "pose", "the local encoding gave no pose"))?;
    let in_first = encoded
        .iter()
        .map(|e| ctx.local.decode(&e.features, PoseTarget::Pose(&first_pose)))
        .collect::<Result<Vec<_>, _>>()?;
    progress(&format!(
        "eval pose invariance: {} poses encoded and decoded ({:.1} s)",
        poses.len(),
        t0.elapsed().as_secs_f64()
    ));
    let (per_vertex_mm, pairs) = pairwise(&canonical);
    let (first_vertex, _) = pairwise(&in_first);
    let n = per_vertex_mm.len().max(1) as f64;
    let total: f64 = per_vertex_mm.iter().sum();
    let bones = ctx.bone_names.len();
    let mut sums = vec![(0usize, 0.0f64, 0.0f64); bones];
    for (i, &e) in per_vertex_mm.iter().enumerate() {
        if let Some(inf) = ctx.weights.vertex(i).first()
            && let Some(s) = sums.get_mut(inf.bone as usize)
        {
            s.0 += 1;
            s.1 += e;
            s.2 = s.2.max(e);
        }
    }
    let mut regions: Vec<RegionError> = sums
        .iter()
        .zip(&ctx.bone_names)
        .filter(|(s, _)| s.0 > 0)
        .map(|(s, name)| RegionError {
            bone: name.clone(),
            vertices: s.0,
            mean_mm: s.1 / s.0 as f64,
            max_mm: s.2,
            share: if total > 0.0 { s.1 / total } else { 0.0 },
        })
        .collect();
    regions.sort_by(|a, b| b.mean_mm.total_cmp(&a.mean_mm));
    Ok(PoseInvarianceReport {
        person: options.person,
        population_seed: ctx.people.population.seed,
        poses,
        mean_mm: total / n,
        max_mm: per_vertex_mm.iter().copied().fold(0.0, f64::max),
        fraction_below_1mm: per_vertex_mm.iter().filter(|&&e| e < 1.0).count() as f64 / n,
        pairs,
        mean_mm_first_pose: first_vertex.iter().sum::<f64>() / n,
        per_vertex_mm,
        regions,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairwise_averages_every_pair() {
        let a = vec![Vec3::ZERO, Vec3::ZERO];
        let b = vec![Vec3::new(0.003, 0.0, 0.0), Vec3::ZERO];
        let c = vec![Vec3::ZERO, Vec3::ZERO];
        let (pv, pairs) = pairwise(&[a, b, c]);
        // Pairs (0,1) 3 mm, (0,2) 0, (1,2) 3 mm on vertex 0.
        assert!((pv[0] - 2.0).abs() < 1e-6, "{pv:?}");
        assert_eq!(pv[1], 0.0);
        assert_eq!(pairs.len(), 3);
        assert!((pairs[0].2 - 1.5).abs() < 1e-6);
    }
}
