//! The priors: shape coefficients near the mean, joints inside human limits.
//!
//! **Shape:** `λ_β Σ_m β_m²` (β in standard deviations), residuals
//! `√λ_β β_m`, Jacobian `√λ_β I`.
//!
//! **Pose:** for every free non-root bone k, `θ_k = log L_k` is the local
//! rotation as a rotation vector in the bone's own rest frame (X, Y along
//! the bone = twist, Z), rad. Two terms:
//! - a weak pull to the canonical pose `λ_θ |θ_k|²` (annealed by the
//!   schedule), residuals `√λ_θ θ_k`;
//! - the limits [`JointLimits`]: per axis a range `[lo, hi]`, penalty
//!   `λ_lim Σ_a ((θ_a − hi)₊² + (lo − θ_a)₊²)`, residuals `√λ_lim (θ_a −
//!   hi)₊` etc.
//!
//! Jacobian: the step turns `L_k ← exp(A_kᵀ δω_k) L_k` (see
//! [`super::jacobian`]), and a left increment `a` of `exp(θ)` changes `θ` by
//! `J_l⁻¹(θ) a`, so `∂θ_k/∂δω_k = J_l⁻¹(θ_k) A_kᵀ` with
//! `J_l⁻¹(θ) = I − ½[θ]× + (1/|θ|² − (1 + cos|θ|)/(2|θ| sin|θ|)) [θ]×²`.

use super::jacobian::{Evaluator, ParamLayout, Posed, rotation_vector};
use glam::{DMat3, DVec3};

/// Per-axis ranges (degrees) of a bone's local rotation vector, in its rest
/// frame: `[x, y (twist about the bone), z]`, each `[lo, hi]`.
pub type AxisRanges = [[f64; 2]; 3];

/// Joint limits by bone name (cmu_mb names); bones not listed get
/// [`JointLimits::default_range`]. The root (global rotation) is never
/// limited. Symmetric ranges, since the sign of flexion about a bone's X
/// differs between the left and right chains of the rig.
#[derive(Debug, Clone, PartialEq)]
pub struct JointLimits {
    /// `(bone name, ranges)`.
    pub bones: Vec<(String, AxisRanges)>,
    /// Range of a bone not listed.
    pub default_range: AxisRanges,
}

fn sym(x: f64, y: f64, z: f64) -> AxisRanges {
    [[-x, x], [-y, y], [-z, z]]
}

impl Default for JointLimits {
    /// Generous human ranges from the relaxed rest pose (degrees, x / twist
    /// / z): spine segments 30 / 20 / 20 each; neck segments 35 / 40 / 30;
    /// head 35 / 45 / 30; clavicles 20 / 15 / 20; upper arms 90 / 60 / 90;
    /// forearms 150 / 80 / 15 (a hinge with pronation, no sideways bend);
    /// hands 70 / 30 / 40; thighs 90 / 45 / 60; shins 150 / 20 / 10 (a
    /// hinge); feet 45 / 20 / 30; hip links 20 / 20 / 20, toes 45 / 45 / 45,
    /// finger bases and thumbs 70 / 70 / 70 (they carry the training frames'
    /// systematic rest offset, see the code); others (the fingers) 30 / 15 /
    /// 30.
    fn default() -> Self {
        let mut bones = Vec::new();
        let mut add = |names: &[&str], r: AxisRanges| {
            for n in names {
                bones.push(((*n).to_string(), r));
            }
        };
        add(&["LowerBack", "Spine", "Spine1"], sym(30.0, 20.0, 20.0));
        add(&["Neck", "Neck1"], sym(35.0, 40.0, 30.0));
        add(&["Head"], sym(35.0, 45.0, 30.0));
        add(&["LeftShoulder", "RightShoulder"], sym(20.0, 15.0, 20.0));
        add(&["LeftArm", "RightArm"], sym(90.0, 60.0, 90.0));
        add(&["LeftForeArm", "RightForeArm"], sym(150.0, 80.0, 15.0));
        add(&["LeftHand", "RightHand"], sym(70.0, 30.0, 40.0));
        add(&["LeftUpLeg", "RightUpLeg"], sym(90.0, 45.0, 60.0));
        add(&["LeftLeg", "RightLeg"], sym(150.0, 20.0, 10.0));
        add(&["LeftFoot", "RightFoot"], sym(45.0, 20.0, 30.0));
        // The training bodies' embedded frames of these bones sit far from
        // the template's canonical structure (the demo truth: finger bases
        // 32°, thumbs 47°, toes 25°, hip links 8-11°; `docs/fit.md`), so
        // their ranges must hold that systematic rest offset.
        add(&["LHipJoint", "RHipJoint"], sym(20.0, 20.0, 20.0));
        add(&["LeftToeBase", "RightToeBase"], sym(45.0, 45.0, 45.0));
        add(
            &["LeftFingerBase", "RightFingerBase", "LThumb", "RThumb"],
            sym(70.0, 70.0, 70.0),
        );
        JointLimits {
            bones,
            default_range: sym(30.0, 15.0, 30.0),
        }
    }
}

impl JointLimits {
    /// Ranges per bone of a skeleton with these bone names, in radians.
    pub fn resolve(&self, bone_names: &[String]) -> Vec<AxisRanges> {
        bone_names
            .iter()
            .map(|name| {
                let r = self
                    .bones
                    .iter()
                    .find(|(n, _)| n == name)
                    .map_or(self.default_range, |(_, r)| *r);
                r.map(|[lo, hi]| [lo.to_radians(), hi.to_radians()])
            })
            .collect()
    }
}

/// `J_l⁻¹(θ)` of SO(3) (module docs).
pub fn left_jacobian_inverse(theta: DVec3) -> DMat3 {
    let a = theta.length();
    let k = skew(theta);
    let coef = if a < 1e-6 {
        1.0 / 12.0
    } else {
        1.0 / (a * a) - (1.0 + a.cos()) / (2.0 * a * a.sin())
    };
    DMat3::IDENTITY - 0.5 * k + coef * (k * k)
}

fn skew(v: DVec3) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, v.z, -v.y),
        DVec3::new(-v.z, 0.0, v.x),
        DVec3::new(v.y, -v.x, 0.0),
    )
}

/// One prior residual: value and its non-zero Jacobian entries.
#[derive(Debug, Clone, PartialEq)]
pub struct PriorResidual {
    /// Residual value (dimensionless: the energy is its square).
    pub value: f64,
    /// `(unknown index, ∂value/∂unknown)`.
    pub jacobian: Vec<(usize, f64)>,
}

/// The weights of the priors in one stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PriorWeights {
    /// `λ_β` of `Σ β²`.
    pub shape: f64,
    /// `λ_θ` of `Σ |θ_k|²` (pull to the canonical pose).
    pub pose: f64,
    /// `λ_lim` of the limit penalty (per rad²).
    pub limits: f64,
}

/// Prior residuals of the free unknowns of `layout` at `posed` (module
/// docs): the pull to the canonical pose and the limits for free non-root
/// bones, `√λ_β β_m` for free shape coefficients. `limits` in radians per
/// bone ([`JointLimits::resolve`]).
pub fn prior_residuals(
    evaluator: &Evaluator<'_>,
    posed: &Posed,
    layout: &ParamLayout,
    limits: &[AxisRanges],
    weights: &PriorWeights,
) -> Vec<PriorResidual> {
    let mut out = Vec::new();
    let emb = evaluator.model().encoding.embedding();
    for &k in &layout.bones {
        if emb.parent(k).is_none() {
            continue;
        }
        let Some(base) = layout.bone_index(k) else {
            continue;
        };
        let theta = rotation_vector(posed.local_rotations[k]);
        // ∂θ/∂δω = J_l⁻¹(θ) A_kᵀ: row a is the a-th row of that matrix.
        let d = left_jacobian_inverse(theta) * evaluator.local_frame(posed, k).transpose();
        let row = |a: usize, s: f64| -> Vec<(usize, f64)> {
            (0..3)
                .map(|c| (base + c, s * d.col(c)[a]))
                .filter(|(_, x)| *x != 0.0)
                .collect()
        };
        let th = theta.to_array();
        if weights.pose > 0.0 {
            let s = weights.pose.sqrt();
            for (a, t) in th.iter().enumerate() {
                out.push(PriorResidual {
                    value: s * t,
                    jacobian: row(a, s),
                });
            }
        }
        if weights.limits > 0.0 {
            let s = weights.limits.sqrt();
            let r = limits.get(k).copied().unwrap_or([[-1e9, 1e9]; 3]);
            for (a, t) in th.iter().enumerate() {
                let [lo, hi] = r[a];
                let excess = if *t > hi {
                    t - hi
                } else if *t < lo {
                    t - lo
                } else {
                    continue;
                };
                out.push(PriorResidual {
                    value: s * excess,
                    jacobian: row(a, s),
                });
            }
        }
    }
    if weights.shape > 0.0 {
        let s = weights.shape.sqrt();
        let sb = layout.shape_index();
        for m in 0..layout.shape.min(posed.beta.len()) {
            out.push(PriorResidual {
                value: s * posed.beta[m],
                jacobian: vec![(sb + m, s)],
            });
        }
    }
    out
}

/// The prior energy of a state: Σ value² over [`prior_residuals`].
pub fn prior_energy(residuals: &[PriorResidual]) -> f64 {
    residuals.iter().map(|r| r.value * r.value).sum()
}
