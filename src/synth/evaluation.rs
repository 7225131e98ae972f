//! The accuracy benchmark's population: people the body model has never seen,
//! designed as an adversary would, to find where the fit breaks.
//!
//! A training body (the default model's, [`super::training`]) is a MakeHuman
//! body: macro values plus detail modifiers, symmetric or nearly so, in a
//! relaxed or an upright booth pose, statures and girths matched to the
//! surveys. An evaluation body differs from every training body **in kind**,
//! not only in seed:
//!
//! | | training | evaluation |
//! |---|---|---|
//! | surface | MakeHuman targets only | targets **plus free-form bumps** ([`crate::body::freeform`]): local fat and muscle of 3-15 mm, σ 2.5-7 cm, that no target (so no model built from targets) holds |
//! | detail modifiers | 6-12 of the girth and scale ones, left = right | all 95, `-trans-`/`-move`/valgus included, **left and right drawn apart** |
//! | stature | the survey's distribution (ANSUR II, truncated at ±3 SD) | **uniform over ±3 SD** of the person's sex |
//! | BMI | log-normal with NHANES moments, solved the same way | **uniform 16-45**, the weight macro solved for it, heavy bodies completed by fat modifiers |
//! | extreme band | — | statures 1.40-2.10 m and / or BMI 40-50, its own set |
//! | pose | relaxed (±15° arms) or upright booth | **scripted booth poses**: arms low or high, bent elbows, a stride (one leg 8-18° forward, the other as far back), head and torso turned, the whole body turned ±50° from the front |
//! | muscle, age | \|N(0, 0.2)\|, 18-80 y | uniform 0-0.6, 18-80 y |
//! | rig | — (meshes) | booth6 and ring6 (another layout and sensor class), each at three resolutions |
//!
//! Every draw comes from a ChaCha8 stream keyed by the population seed, the
//! band and the person index, salted with [`EVALUATION_SALT`], so no
//! evaluation person shares a random stream with a training person even at the
//! same numeric seed; person `i` does not depend on how many are drawn.
//!
//! BMI is mass over stature squared with the mass from the body's enclosed
//! volume at [`crate::body::bmi::BODY_DENSITY_KG_M3`]. Frames and units: booth world (m, +Y up,
//! floor y = 0; the booth's front is +Z), degrees for poses.

use super::people::{PeopleGenerator, SyntheticPerson};
use super::scan::{ScanError, ScanOptions, write_recorded_shots, write_synthetic_session};
use crate::body::bmi::{bmi_of, solve_bmi};
use crate::body::freeform::{FreeformDraw, FreeformField};
use crate::body::macros::{MacroParams, age_value};
use crate::body::population::{
    ANSUR_FEMALE_STATURE, ANSUR_MALE_STATURE, Person, Sex, mirror, solve_height,
};
use crate::body::pose::{PoseError, PoseParams};
use crate::body::shape::{ShapeParams, Shaper};
use crate::calib::Rig;
use crate::geom::{KdTree, TriMesh};
use crate::io::atomic::write_atomic;
use crate::io::ply::{PlyEncoding, encode_mesh_ply};
use crate::io::session::{GROUND_TRUTH_DIR, Manifest};
use glam::Vec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Mixed into every evaluation stream's key (the training generator has its
/// own salt): equal numeric seeds never give equal streams.
pub const EVALUATION_SALT: u64 = 0xE7A1_0A7E_5EED_0001;

/// Which part of the population.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvalBand {
    /// Statures over ANSUR II ±3 SD, BMI 16-45.
    Standard,
    /// Statures 1.40-2.10 m outside ±3 SD and / or BMI 40-50.
    Extreme,
}

impl EvalBand {
    /// The band's name in reports (`standard`, `extreme`).
    pub fn name(self) -> &'static str {
        match self {
            EvalBand::Standard => "standard",
            EvalBand::Extreme => "extreme",
        }
    }
}

/// One evaluation person: everything that made the body, for the record
/// beside its session (`ground_truth/body.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalPerson {
    /// Index in the population.
    pub index: usize,
    /// The band.
    pub band: EvalBand,
    /// Sex.
    pub sex: Sex,
    /// Age (years).
    pub age_years: f32,
    /// Macro values (weight and height solved) and detail modifiers.
    pub shape: ShapeParams,
    /// The free-form field applied to the shaped rest body.
    pub freeform: FreeformField,
    /// The stature drawn (m).
    pub target_stature: f32,
    /// The stature of the canonical body (m).
    pub stature: f32,
    /// The BMI drawn (kg/m²).
    pub target_bmi: f64,
    /// The BMI of the canonical body (kg/m², [`crate::body::bmi::BODY_DENSITY_KG_M3`]).
    pub bmi: f64,
    /// Strength of the fat modifiers (0…1; 0 unless the weight macro alone
    /// could not reach the BMI).
    pub fat: f32,
    /// The pose (degrees).
    pub pose: PoseParams,
    /// What kind of booth pose was drawn (`arms-low`, `step`, `turned`, …).
    pub pose_tags: Vec<String>,
    /// Smallest distance from a hand or forearm vertex to the trunk and
    /// thighs in the posed body (m).
    pub hand_clearance_m: f32,
    /// Poses drawn until the hands kept clear (1 = the first).
    pub pose_attempts: usize,
}

/// The least distance a posed body's hands and forearms keep from its trunk
/// and thighs (m); closer poses are drawn again.
pub const MIN_HAND_CLEARANCE_M: f32 = 0.012;

/// An evaluation person with its meshes.
#[derive(Debug, Clone)]
pub struct EvalSubject {
    /// Who.
    pub person: EvalPerson,
    /// The posed body (template topology, booth world, m): the ground truth
    /// of a scan.
    pub mesh: TriMesh,
    /// The same body in the canonical (rest) pose, grounded: the ground truth
    /// of the canonical body and of the measurements.
    pub canonical: TriMesh,
}

/// The record written beside an evaluation session.
#[derive(Debug, Serialize)]
pub struct EvalTruthRecord<'a> {
    /// Format tag.
    pub format: &'static str,
    /// The person.
    pub person: &'a EvalPerson,
    /// How the ground truth was posed.
    pub posed_with: &'static str,
}

impl EvalSubject {
    /// The JSON record of this person.
    pub fn truth_record(&self) -> EvalTruthRecord<'_> {
        EvalTruthRecord {
            format: "scanbooth-evaluation-person-1",
            person: &self.person,
            posed_with: "MakeHuman default rig (163 bones), dual-quaternion skinning",
        }
    }
}

/// Draws and builds evaluation people.
#[derive(Debug)]
pub struct EvalGenerator<'g> {
    people: &'g PeopleGenerator,
    details: Vec<String>,
    eligible: Vec<bool>,
    hand_vertices: Vec<usize>,
    trunk_vertices: Vec<usize>,
    clear_of_hands: Vec<usize>,
    /// How the free-form fields are drawn.
    pub freeform: FreeformDraw,
}

/// Bones whose skin gets no free-form bump: the head (a face does not grow
/// fat pads the booth would care about, and the crown sets the stature), the
/// hands and the feet.
fn bump_free_bone(name: &str) -> bool {
    name == "Head"
        || name.contains("Hand")
        || name.contains("Finger")
        || name.contains("Thumb")
        || name.contains("Foot")
        || name.contains("Toe")
}

impl<'g> EvalGenerator<'g> {
    /// An evaluation generator over the shaper and rigs of `people`.
    pub fn new(people: &'g PeopleGenerator) -> EvalGenerator<'g> {
        let details = people.shaper().detail_names().to_vec();
        let rig = people.model_rig();
        let weights = rig.weights();
        let dominant: Vec<&str> = (0..weights.vertex_count())
            .map(|i| {
                weights
                    .vertex(i)
                    .iter()
                    .max_by(|a, b| a.weight.total_cmp(&b.weight))
                    .and_then(|inf| rig.rig().bones.get(inf.bone as usize))
                    .map_or("", |b| b.name.as_str())
            })
            .collect();
        let eligible = dominant
            .iter()
            .map(|b| !b.is_empty() && !bump_free_bone(b))
            .collect();
        let of = |keep: &dyn Fn(&str) -> bool| -> Vec<usize> {
            (0..dominant.len()).filter(|&i| keep(dominant[i])).collect()
        };
        let hand_vertices = of(&|b| {
            b.contains("ForeArm")
                || b.contains("Hand")
                || b.contains("Finger")
                || b.contains("Thumb")
        });
        let trunk_vertices = of(&|b| matches!(b, "Hips" | "LowerBack" | "Spine" | "Spine1"));
        let clear_of_hands = of(&|b| {
            matches!(
                b,
                "Hips"
                    | "LowerBack"
                    | "Spine"
                    | "Spine1"
                    | "LHipJoint"
                    | "RHipJoint"
                    | "LeftUpLeg"
                    | "RightUpLeg"
            )
        });
        EvalGenerator {
            people,
            details,
            eligible,
            hand_vertices,
            trunk_vertices,
            clear_of_hands,
            freeform: FreeformDraw::default(),
        }
    }

    fn shaper(&self) -> &Shaper {
        self.people.shaper()
    }

    /// The body vertices of the trunk (cmu_mb's `Hips`, `LowerBack`, `Spine`
    /// or `Spine1` as the dominant bone).
    pub fn trunk_vertices(&self) -> &[usize] {
        &self.trunk_vertices
    }

    /// Smallest distance from a hand or forearm vertex of the posed `mesh` to
    /// a trunk or thigh vertex (m).
    fn hand_clearance(&self, mesh: &TriMesh) -> f32 {
        let trunk: Vec<Vec3> = self
            .clear_of_hands
            .iter()
            .filter_map(|&i| mesh.positions.get(i).copied())
            .collect();
        let tree = KdTree::build(&trunk);
        self.hand_vertices
            .iter()
            .filter_map(|&i| mesh.positions.get(i))
            .filter_map(|&p| tree.nearest(p))
            .map(|n| n.dist_sq.sqrt())
            .fold(f32::INFINITY, f32::min)
    }

    /// Person `index` of band `band` of the population of `seed`, shaped and
    /// posed (module docs).
    pub fn subject(
        &self,
        seed: u64,
        band: EvalBand,
        index: usize,
    ) -> Result<EvalSubject, PoseError> {
        self.subject_turned(seed, band, index, None)
    }

    /// [`EvalGenerator::subject`] with the whole body turned `turn_deg` from
    /// the booth's front (degrees about +Y, to the body's left) instead of
    /// the drawn turn: the same body and every other pose angle, for the
    /// robustness sweep. `None`: the drawn turn.
    pub fn subject_turned(
        &self,
        seed: u64,
        band: EvalBand,
        index: usize,
        turn_deg: Option<f64>,
    ) -> Result<EvalSubject, PoseError> {
        let mut rng = person_rng(seed, band, index);
        let draw = draw_macros(&mut rng, band);
        let details = draw_details(&mut rng, &self.details);
        let ff_seed: u64 = rng.random();
        let pose_seed: u64 = rng.random();

        // Solve the weight macro (then the fat modifiers) for the BMI, the
        // height macro for the stature at every step.
        let mut shape = ShapeParams {
            macros: draw.macros,
            details: details.clone(),
        };
        let solved = solve_bmi(self.shaper(), &shape, &details, draw.stature, draw.bmi, 12)?;
        solved.set(&mut shape, &details);
        let fat = solved.fat;
        let stature_reached = solve_height(self.shaper(), &mut shape, draw.stature)?;
        let template = self.shaper().template();
        let mut full = self.shaper().shape(&shape)?;
        let rest = template.body_mesh(&full)?;
        let mut ff_rng = ChaCha8Rng::seed_from_u64(ff_seed);
        let freeform = FreeformField::draw(&rest, &self.eligible, &self.freeform, &mut ff_rng);
        freeform.apply_to_full(template, &mut full)?;
        let person = Person {
            index,
            sex: draw.sex,
            age_years: draw.age_years,
            shape: shape.clone(),
            target_stature: draw.stature,
            stature: stature_reached,
        };
        // Booth poses until the hands and forearms keep clear of the trunk
        // and thighs: a hand inside a heavy belly is a truth no camera could
        // see. After four draws the arms are raised and the elbows
        // straightened step by step.
        let mut pose_rng = ChaCha8Rng::seed_from_u64(pose_seed);
        let mut attempt = 0;
        let (pose_draw, mesh, canonical, clearance_m) = loop {
            let mut pose_draw = draw_pose(&mut pose_rng);
            if let Some(turn) = turn_deg {
                pose_draw.pose.body_turn = turn;
                pose_draw.tags.retain(|t| t != "turned");
                if turn.abs() > 20.0 {
                    pose_draw.tags.push("turned".to_string());
                }
            }
            if attempt >= 4 {
                let k = (attempt - 3) as f64;
                for side in 0..2 {
                    pose_draw.pose.arm_abduction[side] += 6.0 * k;
                    pose_draw.pose.elbow_flexion[side] *= (1.0 - 0.2 * k).max(0.0);
                }
            }
            let SyntheticPerson {
                mesh, canonical, ..
            } = self
                .people
                .pose_shaped(person.clone(), full.clone(), pose_draw.pose)?;
            let clearance = self.hand_clearance(&mesh);
            attempt += 1;
            if clearance >= MIN_HAND_CLEARANCE_M || attempt >= 9 {
                break (pose_draw, mesh, canonical, clearance);
            }
        };
        let stature = canonical.bounds().map_or(0.0, |b| b.max.y - b.min.y);
        let bmi = bmi_of(&canonical, stature);
        Ok(EvalSubject {
            person: EvalPerson {
                index,
                band,
                sex: draw.sex,
                age_years: draw.age_years,
                shape,
                freeform,
                target_stature: draw.stature,
                stature,
                target_bmi: draw.bmi,
                bmi,
                fat,
                pose: pose_draw.pose,
                pose_tags: pose_draw.tags,
                hand_clearance_m: clearance_m,
                pose_attempts: attempt,
            },
            mesh,
            canonical,
        })
    }
}

/// Where [`write_subject_session`] puts the canonical ground truth, beside
/// `ground_truth/body.ply` (the posed truth).
pub const CANONICAL_TRUTH_FILE: &str = "body_canonical.ply";

/// Records `subject` seen by `rig` into a new session folder `dir` (one shot
/// through the rig's sensor models, sensor noise seeded by `sensor_seed`), with
/// the ground truth beside it: `ground_truth/body.ply` (posed),
/// `ground_truth/body_canonical.ply` (canonical), `ground_truth/body.json`
/// (the [`EvalTruthRecord`]) and `ground_truth/rig.json`. With `recorded`,
/// the manifest holds that rig instead (what the booth believes, e.g. a rig
/// calibrated by the ball) while `rig` still renders the views.
pub fn write_subject_session(
    dir: &Path,
    rig: &Rig,
    recorded: Option<&Rig>,
    subject: &EvalSubject,
    sensor_seed: u64,
) -> Result<Manifest, ScanError> {
    let truth = serde_json::to_value(subject.truth_record()).map_err(|e| ScanError::Io {
        path: dir.join(GROUND_TRUTH_DIR).join("body.json"),
        source: std::io::Error::other(e),
    })?;
    let options = ScanOptions {
        seed: sensor_seed,
        ..ScanOptions::default()
    };
    let id = format!(
        "eval-{}-{:04}",
        subject.person.band.name(),
        subject.person.index
    );
    let manifest = match recorded {
        None => write_synthetic_session(dir, &id, rig, &subject.mesh, Some(&truth), &options)?,
        Some(recorded) => write_recorded_shots(
            dir,
            &id,
            rig,
            recorded,
            &subject.mesh,
            &vec![&subject.mesh; options.shots],
            Some(&truth),
            &options,
        )?,
    };
    let path = dir.join(GROUND_TRUTH_DIR).join(CANONICAL_TRUTH_FILE);
    let bytes = encode_mesh_ply(&subject.canonical, PlyEncoding::BinaryLittleEndian)?;
    write_atomic(&path, &bytes).map_err(|source| ScanError::Io { path, source })?;
    Ok(manifest)
}

/// The stream of person `index` of band `band` of the population of `seed`.
fn person_rng(seed: u64, band: EvalBand, index: usize) -> ChaCha8Rng {
    let band_key: u64 = match band {
        EvalBand::Standard => 1,
        EvalBand::Extreme => 2,
    };
    let mut key = [0u8; 32];
    key[0..8].copy_from_slice(&(seed ^ EVALUATION_SALT).to_le_bytes());
    key[8..16].copy_from_slice(&band_key.to_le_bytes());
    key[16..24].copy_from_slice(&(index as u64).to_le_bytes());
    key[24..32].copy_from_slice(&EVALUATION_SALT.rotate_left(17).to_le_bytes());
    ChaCha8Rng::from_seed(key)
}

struct MacroDraw {
    sex: Sex,
    age_years: f32,
    macros: MacroParams,
    stature: f32,
    bmi: f64,
}

fn normal(rng: &mut ChaCha8Rng, mean: f64, sd: f64) -> f64 {
    Normal::new(mean, sd).map_or(mean, |d| d.sample(rng))
}

fn draw_macros(rng: &mut ChaCha8Rng, band: EvalBand) -> MacroDraw {
    let sex = if rng.random_bool(0.5) {
        Sex::Female
    } else {
        Sex::Male
    };
    let off = normal(rng, 0.0, 0.1).abs().min(0.35) as f32;
    let gender = match sex {
        Sex::Female => off,
        Sex::Male => 1.0 - off,
    };
    let age_years: f32 = rng.random_range(18.0..80.0);
    let r: [f32; 3] = [
        rng.random_range(0.02..1.0),
        rng.random_range(0.02..1.0),
        rng.random_range(0.02..1.0),
    ];
    let sum: f32 = r.iter().sum();
    let stats = match sex {
        Sex::Female => ANSUR_FEMALE_STATURE,
        Sex::Male => ANSUR_MALE_STATURE,
    };
    let (stature, bmi) = match band {
        EvalBand::Standard => {
            let z: f64 = rng.random_range(-3.0..3.0);
            (stats.mean + z * stats.sd, rng.random_range(16.0..45.0))
        }
        EvalBand::Extreme => {
            // Tall or short beyond ±3 SD, heavy (BMI 40-50), or both.
            let kind = rng.random_range(0..3u32);
            let extreme_stature = |rng: &mut ChaCha8Rng| {
                let lo = (stats.mean - 3.0 * stats.sd).max(1.40);
                let hi = (stats.mean + 3.0 * stats.sd).min(2.10);
                let below = lo - 1.40;
                let above = 2.10 - hi;
                let u = rng.random_range(0.0..(below + above));
                if u < below {
                    1.40 + u
                } else {
                    hi + (u - below)
                }
            };
            match kind {
                0 => (extreme_stature(rng), rng.random_range(16.0..40.0)),
                1 => (
                    stats.mean + rng.random_range(-3.0..3.0) * stats.sd,
                    rng.random_range(40.0..50.0),
                ),
                _ => (extreme_stature(rng), rng.random_range(40.0..50.0)),
            }
        }
    };
    let macros = MacroParams {
        gender,
        age: age_value(age_years).unwrap_or(0.5),
        muscle: rng.random_range(0.0..0.6),
        weight: 0.5,
        height: 0.5,
        proportions: rng.random_range(0.1..0.9),
        african: r[0] / sum,
        asian: r[1] / sum,
        caucasian: r[2] / sum,
    };
    MacroDraw {
        sex,
        age_years,
        macros,
        stature: stature as f32,
        bmi,
    }
}

/// 10-18 modifiers of all 95: value N(0, 0.3) clamped to ±0.9 (moves,
/// translations and valgus at half that); a left/right modifier comes with its
/// twin at the same base value plus an independent N(0, 0.15) per side.
fn draw_details(rng: &mut ChaCha8Rng, all: &[String]) -> Vec<(String, f32)> {
    let count = rng.random_range(10..=18usize);
    let mut chosen: Vec<(String, f32)> = Vec::new();
    let mut attempts = 0;
    while chosen.len() < count && !all.is_empty() && attempts < 1000 {
        attempts += 1;
        let name = &all[rng.random_range(0..all.len())];
        if chosen.iter().any(|(n, _)| n == name) {
            continue;
        }
        let scale = if name.contains("-trans-") || name.contains("-move") || name.contains("valgus")
        {
            0.5
        } else {
            1.0
        };
        let base = normal(rng, 0.0, 0.3 * scale);
        let side = |rng: &mut ChaCha8Rng| {
            (base + normal(rng, 0.0, 0.15 * scale)).clamp(-0.9 * scale, 0.9 * scale) as f32
        };
        match mirror(name).filter(|t| all.contains(t)) {
            Some(t) => {
                if chosen.iter().any(|(n, _)| *n == t) {
                    continue;
                }
                let (a, b) = (side(rng), side(rng));
                chosen.push((name.clone(), a));
                chosen.push((t, b));
            }
            None => chosen.push((name.clone(), base.clamp(-0.9 * scale, 0.9 * scale) as f32)),
        }
    }
    chosen
}

struct PoseDraw {
    pose: PoseParams,
    tags: Vec<String>,
}

/// The scripted booth poses (module docs): each limb and the trunk draw a
/// class, and the whole body a turn.
fn draw_pose(rng: &mut ChaCha8Rng) -> PoseDraw {
    let mut tags = Vec::new();
    let mut p = PoseParams::default();
    // Arms: low (hanging, close to the body), as asked, or high (towards
    // horizontal); the right arm takes the left's class 70 % of the time.
    let class_l = rng.random_range(0..3u32);
    let class_r = if rng.random_bool(0.7) {
        class_l
    } else {
        rng.random_range(0..3u32)
    };
    for (side, class) in [(0, class_l), (1, class_r)] {
        p.arm_abduction[side] = match class {
            0 => rng.random_range(-22.0..-10.0),
            1 => rng.random_range(-10.0..10.0),
            _ => rng.random_range(15.0..40.0),
        };
        p.arm_flexion[side] = normal(rng, 0.0, 10.0).clamp(-25.0, 25.0);
    }
    if class_l == 0 || class_r == 0 {
        tags.push("arms-low".to_string());
    }
    if class_l == 2 || class_r == 2 {
        tags.push("arms-high".to_string());
    }
    let bent = rng.random_bool(0.5);
    for side in 0..2 {
        p.elbow_flexion[side] = if bent {
            rng.random_range(20.0..60.0)
        } else {
            rng.random_range(0.0..15.0)
        };
        p.hip_abduction[side] = rng.random_range(0.0..12.0);
        p.knee_flexion[side] = rng.random_range(0.0..8.0);
    }
    if bent {
        tags.push("elbows-bent".to_string());
    }
    if rng.random_bool(0.3) {
        // A stride with both feet on the floor: one leg forward and the other
        // back by the same angle, knees nearly straight (a bent front knee
        // or an unequal stride would lift a foot off the floor).
        let front = rng.random_range(0..2usize);
        let a = rng.random_range(8.0..18.0);
        p.hip_flexion[front] = a;
        p.hip_flexion[1 - front] = -a;
        for side in 0..2 {
            p.knee_flexion[side] = rng.random_range(0.0..4.0);
        }
        tags.push("step".to_string());
    }
    p.torso_twist = normal(rng, 0.0, 8.0).clamp(-20.0, 20.0);
    p.torso_tilt = normal(rng, 0.0, 4.0).clamp(-10.0, 10.0);
    p.torso_lean = normal(rng, 0.0, 5.0).clamp(-12.0, 12.0);
    p.head_twist = normal(rng, 0.0, 15.0).clamp(-35.0, 35.0);
    p.head_tilt = normal(rng, 0.0, 6.0).clamp(-15.0, 15.0);
    p.head_nod = normal(rng, 0.0, 10.0).clamp(-20.0, 20.0);
    if p.torso_twist.abs() > 8.0 || p.head_twist.abs() > 15.0 {
        tags.push("head-torso-turned".to_string());
    }
    p.body_turn = rng.random_range(-50.0..50.0);
    if p.body_turn.abs() > 20.0 {
        tags.push("turned".to_string());
    }
    PoseDraw { pose: p, tags }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_by_seed_band_index_and_from_the_plain_seed() {
        let a: u64 = person_rng(7, EvalBand::Standard, 3).random();
        assert_eq!(a, person_rng(7, EvalBand::Standard, 3).random::<u64>());
        assert_ne!(a, person_rng(8, EvalBand::Standard, 3).random::<u64>());
        assert_ne!(a, person_rng(7, EvalBand::Extreme, 3).random::<u64>());
        assert_ne!(a, person_rng(7, EvalBand::Standard, 4).random::<u64>());
        assert_ne!(a, ChaCha8Rng::seed_from_u64(7).random::<u64>());
    }

    #[test]
    fn draws_cover_the_stated_ranges() {
        let mut statures = Vec::new();
        let mut bmis = Vec::new();
        let mut turns = Vec::new();
        for i in 0..400 {
            let mut rng = person_rng(1, EvalBand::Standard, i);
            let d = draw_macros(&mut rng, EvalBand::Standard);
            d.macros.validate().unwrap();
            let stats = match d.sex {
                Sex::Female => ANSUR_FEMALE_STATURE,
                Sex::Male => ANSUR_MALE_STATURE,
            };
            let z = (f64::from(d.stature) - stats.mean) / stats.sd;
            assert!(z.abs() <= 3.0 + 1e-6, "{z}");
            statures.push(z);
            assert!((16.0..45.0).contains(&d.bmi));
            bmis.push(d.bmi);
            turns.push(draw_pose(&mut rng).pose.body_turn);
        }
        let max = |v: &[f64]| v.iter().copied().fold(f64::MIN, f64::max);
        let min = |v: &[f64]| v.iter().copied().fold(f64::MAX, f64::min);
        assert!(min(&statures) < -2.8 && max(&statures) > 2.8);
        assert!(min(&bmis) < 17.0 && max(&bmis) > 44.0);
        assert!(min(&turns) < -45.0 && max(&turns) > 45.0);
        for i in 0..200 {
            let mut rng = person_rng(1, EvalBand::Extreme, i);
            let d = draw_macros(&mut rng, EvalBand::Extreme);
            let stats = match d.sex {
                Sex::Female => ANSUR_FEMALE_STATURE,
                Sex::Male => ANSUR_MALE_STATURE,
            };
            let z = (f64::from(d.stature) - stats.mean) / stats.sd;
            assert!((1.40..=2.10).contains(&d.stature), "{}", d.stature);
            assert!(z.abs() >= 3.0 - 1e-6 || d.bmi >= 40.0, "{z} {}", d.bmi);
        }
    }

    #[test]
    fn twins_get_their_own_values() {
        let all: Vec<String> = [
            "arms/l-upperarm-fat-decr|incr",
            "arms/r-upperarm-fat-decr|incr",
            "stomach/stomach-pregnant-decr|incr",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut differ = 0;
        for _ in 0..50 {
            let d = draw_details(&mut rng, &all);
            let l = d.iter().find(|(n, _)| n.contains("/l-")).map(|x| x.1);
            let r = d.iter().find(|(n, _)| n.contains("/r-")).map(|x| x.1);
            assert_eq!(l.is_some(), r.is_some());
            if l != r {
                differ += 1;
            }
        }
        assert!(differ > 40);
    }
}
