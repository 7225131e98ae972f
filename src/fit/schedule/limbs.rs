//! The limb search: a discrete search over each limb's pose between the
//! rigid stage and the pose stages (and once more on the fitted shape), so
//! that an arm held out or bent, or a leg in a stride, is not left where the
//! mean pose put it. Gradient steps only see pairs within the distance bound;
//! a forearm 20 cm from the model's has none, and the local minimum keeps it
//! at the model's side.
//!
//! For each limb in turn (left arm, right arm, left leg, right leg; a limb
//! whose bones the model lacks or does not free is skipped), on top of the
//! current pose:
//!
//! 1. the **root bone** (upper arm, thigh) is turned about body axes —
//!    abduction about the body's front axis, flexion about its left-right
//!    axis, `L ← Cᵀ q C · L` with `C` the bone's canonical world rotation, so
//!    the axes are the body's, carried by the parent — over a grid, scored on
//!    the root bone's own skin;
//! 2. the **middle bone** (forearm, shin) is bent about its local X axis (the
//!    hinge, both signs: the embedded frames' X is the hinge up to its sign)
//!    over a grid, scored on the skin of the middle bone and below;
//! 3. the root's grid is refined by ±[`FINE_STEP_DEG`] around the best,
//!    scored on the whole limb.
//!
//! A part's score is the truncated score of the facing trials restricted to
//! what the part changes:
//!
//! ```text
//! S(c) = Σ_{i ∈ P} t(d(v_i(c), scan), n_i(c)) + Σ_k min(d_O(k), t(d(q_k, {v_i(c)}_{i ∈ P})))
//! ```
//!
//! (τ² also when the sample lies more than [`INSIDE_TOLERANCE_M`] behind the
//! scan surface: inside the scanned body, where no skin can be; so an arm
//! cannot score by hiding in the trunk), `P` about [`LIMB_SAMPLES`] vertices of the part spread evenly by skin area
//! (so each stands for the same area and the finely tessellated hand does not
//! outweigh the arm), `t(d) = min(d², τ²)` (τ² too when the
//! pair's normals differ by more than the normal bound), `d_O(k)` the scan
//! sample `q_k`'s distance to the nearest model sample outside the limb (held
//! while the limb is searched), the part's normals turned with their dominant
//! bone. The current pose is always a candidate, so a search never makes a
//! part's score worse. Units: degrees in the grids, metres elsewhere.

use super::Problem;
use super::result::LimbChoice;
use crate::fit::error::FitError;
use crate::fit::jacobian::FitState;
use crate::fit::stats::vertex_normals;
use crate::geom::KdTree;
use glam::{DQuat, DVec3, Vec3};

/// One limb of the search.
struct Limb {
    /// Name in reports.
    name: &'static str,
    /// The limb's root bone (cmu_mb).
    root: &'static str,
    /// Its middle bone (hinge).
    middle: &'static str,
    /// Body axis of abduction (away from the body's midline).
    abduction_axis: DVec3,
    /// Abduction angles tried (degrees).
    abduction: &'static [f64],
    /// Flexion angles tried (degrees, forward positive).
    flexion: &'static [f64],
    /// Hinge angles tried at the middle bone (degrees).
    bend: &'static [f64],
}

const ARM_ABDUCTION: &[f64] = &[-25.0, -12.0, 0.0, 12.0, 25.0, 40.0];
const ARM_FLEXION: &[f64] = &[-25.0, -10.0, 0.0, 10.0, 25.0, 40.0];
const ARM_BEND: &[f64] = &[-75.0, -50.0, -25.0, 0.0, 25.0, 50.0, 75.0];
const LEG_ABDUCTION: &[f64] = &[-6.0, 0.0, 6.0, 12.0];
const LEG_FLEXION: &[f64] = &[-20.0, -10.0, 0.0, 10.0, 20.0];
const LEG_BEND: &[f64] = &[-25.0, -12.0, 0.0, 12.0, 25.0];

const LIMBS: [Limb; 4] = [
    Limb {
        name: "left arm",
        root: "LeftArm",
        middle: "LeftForeArm",
        abduction_axis: DVec3::Z,
        abduction: ARM_ABDUCTION,
        flexion: ARM_FLEXION,
        bend: ARM_BEND,
    },
    Limb {
        name: "right arm",
        root: "RightArm",
        middle: "RightForeArm",
        abduction_axis: DVec3::NEG_Z,
        abduction: ARM_ABDUCTION,
        flexion: ARM_FLEXION,
        bend: ARM_BEND,
    },
    Limb {
        name: "left leg",
        root: "LeftUpLeg",
        middle: "LeftLeg",
        abduction_axis: DVec3::Z,
        abduction: LEG_ABDUCTION,
        flexion: LEG_FLEXION,
        bend: LEG_BEND,
    },
    Limb {
        name: "right leg",
        root: "RightUpLeg",
        middle: "RightLeg",
        abduction_axis: DVec3::NEG_Z,
        abduction: LEG_ABDUCTION,
        flexion: LEG_FLEXION,
        bend: LEG_BEND,
    },
];

/// Step of the finer root grid around the best coarse candidate (degrees).
pub const FINE_STEP_DEG: f64 = 6.0;
/// A limb sample this far behind the scan surface at its nearest scan point
/// (along that point's normal, m) is inside the scanned body, where no skin
/// can be: it counts as unmatched. Keeps an arm from hiding in the trunk.
pub const INSIDE_TOLERANCE_M: f64 = 0.015;
/// Skin samples per scored part.
pub const LIMB_SAMPLES: usize = 250;

/// Which part of a limb a score looks at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    /// The root bone's own skin.
    Root,
    /// The middle bone's skin and below.
    Distal,
    /// The whole limb.
    Whole,
}

/// One skin sample of a limb.
#[derive(Debug, Clone, Copy)]
struct Sample {
    vertex: usize,
    bone: usize,
    /// Normal at the state the scorer was made at.
    normal: DVec3,
    root_part: bool,
}

/// The limb's samples and the fixed part of its score.
struct LimbScorer<'p> {
    problem: &'p Problem<'p, 'p>,
    samples: Vec<Sample>,
    /// Rotation of each bone at the state the scorer was made at.
    rotations: Vec<DQuat>,
    /// Per scan sample: its truncated score against the model samples
    /// outside the limb.
    other: Vec<f64>,
    tau_sq: f64,
    cos_max: f64,
}

impl Problem<'_, '_> {
    /// Runs the limb search from `state` (module docs); returns what was
    /// chosen per limb.
    pub(super) fn search_limbs(&self, state: &mut FitState) -> Result<Vec<LimbChoice>, FitError> {
        let names = &self.ev.model().encoding.embedding().bone_names;
        let index = |n: &str| names.iter().position(|b| b == n);
        let canonical = self.canonical_world_rotations();
        let mut choices = Vec::new();
        for limb in &LIMBS {
            let (Some(root), Some(middle)) = (index(limb.root), index(limb.middle)) else {
                continue;
            };
            if !self.free_bones.contains(&root) {
                continue;
            }
            let bend_free = self.free_bones.contains(&middle);
            let scorer = LimbScorer::new(self, state, root, middle)?;
            if scorer.samples.is_empty() {
                continue;
            }
            let c_root = canonical[root];
            let turned = |abd: f64, flex: f64, bend: f64| -> FitState {
                let mut s = state.clone();
                let q = DQuat::from_axis_angle(limb.abduction_axis, abd.to_radians())
                    * DQuat::from_axis_angle(DVec3::NEG_X, flex.to_radians());
                let local = c_root.inverse() * q * c_root;
                s.pose.local_rotations[root] = (local * s.pose.local_rotations[root]).normalize();
                if bend != 0.0 && bend_free {
                    s.pose.local_rotations[middle] = (s.pose.local_rotations[middle]
                        * DQuat::from_axis_angle(DVec3::X, bend.to_radians()))
                    .normalize();
                }
                s
            };
            let mut candidates = 0;
            let mut best_of = |part: Part,
                               grid: &mut dyn Iterator<Item = (f64, f64, f64)>,
                               start: (f64, f64, f64)|
             -> Result<(f64, f64, f64), FitError> {
                let mut best = (
                    scorer.score(&turned(start.0, start.1, start.2), part)?,
                    start,
                );
                candidates += 1;
                for c in grid {
                    if c == start {
                        continue;
                    }
                    candidates += 1;
                    let s = scorer.score(&turned(c.0, c.1, c.2), part)?;
                    if s < best.0 {
                        best = (s, c);
                    }
                }
                Ok(best.1)
            };
            let before = scorer.score(&turned(0.0, 0.0, 0.0), Part::Whole)?;
            let mut root_grid = limb
                .abduction
                .iter()
                .flat_map(|&a| limb.flexion.iter().map(move |&f| (a, f, 0.0)));
            let (abd, flex, _) = best_of(Part::Root, &mut root_grid, (0.0, 0.0, 0.0))?;
            let bends: &[f64] = if bend_free { limb.bend } else { &[] };
            let mut bend_grid = bends.iter().map(|&b| (abd, flex, b));
            let (_, _, bend) = best_of(Part::Distal, &mut bend_grid, (abd, flex, 0.0))?;
            let steps = [-FINE_STEP_DEG, 0.0, FINE_STEP_DEG];
            let mut fine_grid = steps
                .iter()
                .flat_map(|&da| steps.iter().map(move |&df| (abd + da, flex + df, bend)));
            let (abd, flex, bend) = best_of(Part::Whole, &mut fine_grid, (abd, flex, bend))?;
            // The whole limb decides between the search's result and the
            // current pose: parts scored apart can trade against each other.
            let after = scorer.score(&turned(abd, flex, bend), Part::Whole)?;
            let (abd, flex, bend, after) = if after < before {
                (abd, flex, bend, after)
            } else {
                (0.0, 0.0, 0.0, before)
            };
            *state = turned(abd, flex, bend);
            choices.push(LimbChoice {
                limb: limb.name,
                abduction_deg: abd,
                flexion_deg: flex,
                bend_deg: bend,
                score_before: before,
                score_after: after,
                candidates,
            });
        }
        Ok(choices)
    }

    /// Each bone's canonical world rotation `C_j = C_parent · Q_j`.
    fn canonical_world_rotations(&self) -> Vec<DQuat> {
        let emb = self.ev.model().encoding.embedding();
        let mut c: Vec<DQuat> = Vec::with_capacity(emb.bone_count());
        for j in 0..emb.bone_count() {
            let q = emb.canonical_bone_to_parent[j];
            let w = match emb.parent(j) {
                Some(p) => c[p] * q,
                None => q,
            };
            c.push(w.normalize());
        }
        c
    }
}

impl<'p> LimbScorer<'p> {
    fn new(
        problem: &'p Problem<'p, 'p>,
        state: &FitState,
        root: usize,
        middle: usize,
    ) -> Result<LimbScorer<'p>, FitError> {
        let ev = problem.ev;
        let enc = ev.model().encoding;
        let triangles = ev.model().triangles;
        let posed = ev.pose(state)?;
        let positions = ev.vertices(&posed);
        let normals = vertex_normals(&positions, triangles);
        let dominant: Vec<Option<usize>> = (0..positions.len())
            .map(|i| {
                enc.weights()
                    .vertex(i)
                    .iter()
                    .max_by(|a, b| a.weight.total_cmp(&b.weight))
                    .map(|inf| inf.bone as usize)
            })
            .collect();
        let in_limb = |i: usize| dominant[i].is_some_and(|b| ev.ancestors(b).contains(&root));
        // `Some(true)`: the root bone's skin; `Some(false)`: the middle bone's
        // and below.
        let part_of = |i: usize| -> Option<bool> {
            let b = dominant[i]?;
            if b == root {
                Some(true)
            } else if ev.ancestors(b).contains(&middle) {
                Some(false)
            } else {
                None
            }
        };
        // Vertex areas (a third of each adjacent triangle) on the posed body.
        let mut area = vec![0.0f64; positions.len()];
        for t in triangles {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let third = (b - a).cross(c - a).length() / 6.0;
            for &i in t {
                area[i as usize] += third;
            }
        }
        let mut samples = Vec::new();
        for part_is_root in [true, false] {
            let members: Vec<usize> = (0..positions.len())
                .filter(|&i| part_of(i) == Some(part_is_root))
                .collect();
            let total: f64 = members.iter().map(|&i| area[i]).sum();
            if members.is_empty() || total <= 0.0 {
                continue;
            }
            let spacing = total / LIMB_SAMPLES as f64;
            let mut acc = 0.0;
            for &i in &members {
                let next = ((acc / spacing - 0.5).ceil().max(0.0) + 0.5) * spacing;
                if next < acc + area[i] {
                    samples.push(Sample {
                        vertex: i,
                        bone: dominant[i].unwrap_or(root),
                        normal: normals[i].as_dvec3(),
                        root_part: part_is_root,
                    });
                }
                acc += area[i];
            }
        }
        let others: Vec<(Vec3, Vec3)> = problem
            .samples
            .iter()
            .filter(|&&i| !in_limb(i))
            .map(|&i| (positions[i].as_vec3(), normals[i]))
            .collect();
        let tau_sq = problem.options.facing_tau * problem.options.facing_tau;
        let cos_max = problem.options.max_normal_angle_deg.to_radians().cos();
        let tree = KdTree::build(&others.iter().map(|o| o.0).collect::<Vec<_>>());
        let other = problem
            .scan
            .samples
            .iter()
            .map(|&k| match tree.nearest(problem.scan.positions[k]) {
                Some(h) if f64::from(problem.scan.normals[k].dot(others[h.index].1)) >= cos_max => {
                    f64::from(h.dist_sq).min(tau_sq)
                }
                _ => tau_sq,
            })
            .collect();
        let rotations = posed
            .frames
            .iter()
            .map(|f| DQuat::from_mat3(&f.rotation))
            .collect();
        Ok(LimbScorer {
            problem,
            samples,
            rotations,
            other,
            tau_sq,
            cos_max,
        })
    }

    /// The restricted score of `state` over `part` (module docs).
    fn score(&self, state: &FitState, part: Part) -> Result<f64, FitError> {
        let p = self.problem;
        let posed = p.ev.pose(state)?;
        let mut pts = Vec::with_capacity(self.samples.len());
        let mut nrm = Vec::with_capacity(self.samples.len());
        let mut total = 0.0;
        for s in &self.samples {
            let keep = match part {
                Part::Root => s.root_part,
                Part::Distal => !s.root_part,
                Part::Whole => true,
            };
            if !keep {
                continue;
            }
            let v = p.ev.vertex(&posed, s.vertex).as_vec3();
            let turn =
                DQuat::from_mat3(&posed.frames[s.bone].rotation) * self.rotations[s.bone].inverse();
            let n = (turn * s.normal).as_vec3();
            total += match p.scan.tree.nearest(v) {
                Some(h)
                    if f64::from(p.scan.normals[h.index].dot(n)) >= self.cos_max
                        && f64::from(
                            (v - p.scan.positions[h.index]).dot(p.scan.normals[h.index]),
                        ) >= -INSIDE_TOLERANCE_M =>
                {
                    f64::from(h.dist_sq).min(self.tau_sq)
                }
                _ => self.tau_sq,
            };
            pts.push(v);
            nrm.push(n);
        }
        let tree = KdTree::build(&pts);
        for (s, &k) in p.scan.samples.iter().enumerate() {
            let mine = match tree.nearest(p.scan.positions[k]) {
                Some(h) if f64::from(p.scan.normals[k].dot(nrm[h.index])) >= self.cos_max => {
                    f64::from(h.dist_sq).min(self.tau_sq)
                }
                _ => self.tau_sq,
            };
            total += mine.min(self.other[s]);
        }
        Ok(total)
    }
}
