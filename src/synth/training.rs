//! The default body model's training population: synthetic adults that span
//! real bodies — survey statures and BMIs out to the heavy end a booth sees —
//! made only of MakeHuman targets, so that every training body lies in the
//! span a target-based model can reach.
//!
//! Person `i` of seed `s` (a ChaCha8 stream keyed by `s`, `i` and
//! [`TRAINING_SALT`]; person `i` does not depend on how many are drawn):
//!
//! - **sex** female with probability ½; gender |N(0, 0.08)| from its end; age
//!   uniform 18-80 years; race shares uniform and normalised; proportions
//!   N(0.5, 0.12) clamped to [0, 1]; muscle |N(0, 0.2)| folded into [0, 1];
//! - **stature** from the person's sex in ANSUR II (women 1628.5 ± 64.2 mm,
//!   men 1756 ± 69 mm), truncated at ±3 SD;
//! - **BMI** log-normal with the moments of US adults in NHANES 2017-March
//!   2020, rounded (women 29.9 ± 7.6, men 29.4 ± 6.3 kg/m²), truncated to
//!   [16, 52]; the weight macro, the fat modifiers and the muscle macro are
//!   solved for it ([`crate::body::bmi::solve_bmi`]), the height macro for the
//!   stature;
//! - **details**: 6-12 of the modifiers that change girth, volume or local
//!   scale ([`population_detail_modifiers`]: no `-trans-`, `-move`, valgus),
//!   each N(0, 0.3) clamped to [−1, 1]; a left/right modifier brings its twin
//!   with the same value (symmetric bodies);
//! - **pose**, posed by MakeHuman's 163-bone rig with dual-quaternion skinning
//!   (the model uses the 31-bone rig with LBS): half in the paper's relaxed
//!   pose ([`PoseVariation::default`]), half in an upright booth pose drawn
//!   from the wider [`upright_booth_variation`]. No body turn (the local
//!   encoding removes the global rotation anyway).
//!
//! What the training bodies never have, and the evaluation bodies
//! ([`super::evaluation`]) do: free-form surface variation, left and right
//! drawn apart, the moving and translating modifiers, uniform ±3 SD statures
//! and BMIs, the extreme band, scripted booth poses with steps and turns.
//! Units: metres, kg/m², degrees.

use super::people::{PeopleGenerator, SyntheticPerson};
use crate::body::bmi::{bmi_of, solve_bmi};
use crate::body::macros::{MacroParams, age_value};
use crate::body::population::{
    ANSUR_FEMALE_STATURE, ANSUR_MALE_STATURE, Person, Sex, mirror, population_detail_modifiers,
    solve_height,
};
use crate::body::pose::{PoseError, PoseParams, PoseVariation};
use crate::geom::TriMesh;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, LogNormal, Normal};
use serde::{Deserialize, Serialize};

/// Mixed into every training stream's key (the evaluation generator has its
/// own salt): equal numeric seeds never give equal streams.
pub const TRAINING_SALT: u64 = 0x7A41_11E0_5EED_0002;

/// The default model's training seed. The fixtures' population seed and the
/// evaluation seeds are other streams (other generators, other salts).
pub const DEFAULT_TRAINING_SEED: u64 = 20_270_101;

/// NHANES 2017-March 2020 adult BMI, women: mean, SD (kg/m², rounded).
pub const NHANES_FEMALE_BMI: (f64, f64) = (29.9, 7.6);
/// NHANES 2017-March 2020 adult BMI, men: mean, SD (kg/m², rounded).
pub const NHANES_MALE_BMI: (f64, f64) = (29.4, 6.3);

/// Which pose a training body stands in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrainingPose {
    /// The paper's relaxed default pose.
    Relaxed,
    /// An upright booth pose ([`upright_booth_variation`]).
    Upright,
}

/// One training person.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingPerson {
    /// Index in the population.
    pub index: usize,
    /// Sex.
    pub sex: Sex,
    /// Age (years).
    pub age_years: f32,
    /// Macro values (weight, muscle and height solved) and details.
    pub shape: crate::body::shape::ShapeParams,
    /// The stature drawn (m).
    pub target_stature: f32,
    /// The canonical body's stature (m).
    pub stature: f32,
    /// The BMI drawn (kg/m²).
    pub target_bmi: f64,
    /// The canonical body's BMI (kg/m²).
    pub bmi: f64,
    /// Strength of the fat modifiers (0…1).
    pub fat: f32,
    /// The pose kind.
    pub pose_kind: TrainingPose,
    /// The pose (degrees).
    pub pose: PoseParams,
}

/// A training person with its meshes.
#[derive(Debug, Clone)]
pub struct TrainingSubject {
    /// Who.
    pub person: TrainingPerson,
    /// The posed body (template topology, world m): the model's instance.
    pub mesh: TriMesh,
    /// The canonical (rest) body, grounded.
    pub canonical: TriMesh,
}

/// The upright booth pose of the training population: arms ±30° about the
/// rest (wider than the relaxed pose's ±15°), arm flexion SD 10°, elbows
/// 0-45°, legs apart 0-14°, knees 0-12°, torso 6° and head 12° SD.
pub fn upright_booth_variation() -> PoseVariation {
    PoseVariation {
        arm_abduction: 30.0,
        arm_flexion_sd: 10.0,
        elbow_flexion: 45.0,
        hip_abduction: 14.0,
        knee_flexion: 12.0,
        torso_sd: 6.0,
        head_sd: 12.0,
    }
}

/// Draws and builds training people.
#[derive(Debug)]
pub struct TrainingGenerator<'g> {
    people: &'g PeopleGenerator,
    details: Vec<String>,
}

fn person_rng(seed: u64, index: usize) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[0..8].copy_from_slice(&(seed ^ TRAINING_SALT).to_le_bytes());
    key[8..16].copy_from_slice(&(index as u64).to_le_bytes());
    key[16..24].copy_from_slice(&TRAINING_SALT.rotate_left(29).to_le_bytes());
    ChaCha8Rng::from_seed(key)
}

fn normal(rng: &mut ChaCha8Rng, mean: f64, sd: f64) -> f64 {
    Normal::new(mean, sd).map_or(mean, |d| d.sample(rng))
}

/// A log-normal draw with mean `m` and SD `s`, redrawn until it lies in
/// `[lo, hi]` (at most 100 draws, then clamped).
fn log_normal(rng: &mut ChaCha8Rng, (m, s): (f64, f64), lo: f64, hi: f64) -> f64 {
    let sigma2 = (1.0 + (s * s) / (m * m)).ln();
    let mu = m.ln() - 0.5 * sigma2;
    let Ok(d) = LogNormal::new(mu, sigma2.sqrt()) else {
        return m.clamp(lo, hi);
    };
    let mut v = m;
    for _ in 0..100 {
        v = d.sample(rng);
        if (lo..=hi).contains(&v) {
            return v;
        }
    }
    v.clamp(lo, hi)
}

fn fold_unit(v: f64) -> f64 {
    let r = v.abs().rem_euclid(2.0);
    if r > 1.0 { 2.0 - r } else { r }
}

impl<'g> TrainingGenerator<'g> {
    /// A training generator over the shaper and rigs of `people`.
    pub fn new(people: &'g PeopleGenerator) -> TrainingGenerator<'g> {
        TrainingGenerator {
            details: population_detail_modifiers(people.shaper().detail_names()),
            people,
        }
    }

    /// Person `index` of the population of `seed`, shaped and posed (module
    /// docs).
    pub fn subject(&self, seed: u64, index: usize) -> Result<TrainingSubject, PoseError> {
        let mut rng = person_rng(seed, index);
        let sex = if rng.random_bool(0.5) {
            Sex::Female
        } else {
            Sex::Male
        };
        let off = normal(&mut rng, 0.0, 0.08).abs().min(0.3) as f32;
        let gender = match sex {
            Sex::Female => off,
            Sex::Male => 1.0 - off,
        };
        let age_years: f32 = rng.random_range(18.0..80.0);
        let r: [f32; 3] = [
            rng.random_range(0.05..1.0),
            rng.random_range(0.05..1.0),
            rng.random_range(0.05..1.0),
        ];
        let sum: f32 = r.iter().sum();
        let (stats, bmi_moments) = match sex {
            Sex::Female => (ANSUR_FEMALE_STATURE, NHANES_FEMALE_BMI),
            Sex::Male => (ANSUR_MALE_STATURE, NHANES_MALE_BMI),
        };
        let z = normal(&mut rng, 0.0, 1.0).clamp(-3.0, 3.0);
        let target_stature = (stats.mean + z * stats.sd) as f32;
        let target_bmi = log_normal(&mut rng, bmi_moments, 16.0, 52.0);
        let macros = MacroParams {
            gender,
            age: age_value(age_years).unwrap_or(0.5),
            muscle: fold_unit(normal(&mut rng, 0.0, 0.2)) as f32,
            weight: 0.5,
            height: 0.5,
            proportions: normal(&mut rng, 0.5, 0.12).clamp(0.0, 1.0) as f32,
            african: r[0] / sum,
            asian: r[1] / sum,
            caucasian: r[2] / sum,
        };
        let details = self.draw_details(&mut rng);
        let upright = rng.random_bool(0.5);
        let pose_seed: u64 = rng.random();
        let (pose_kind, pose) = if upright {
            (
                TrainingPose::Upright,
                upright_booth_variation().sample(pose_seed),
            )
        } else {
            (
                TrainingPose::Relaxed,
                PoseVariation::default().sample(pose_seed),
            )
        };
        let shaper = self.people.shaper();
        let mut shape = crate::body::shape::ShapeParams {
            macros,
            details: details.clone(),
        };
        let solved = solve_bmi(shaper, &shape, &details, target_stature, target_bmi, 10)?;
        solved.set(&mut shape, &details);
        let reached = solve_height(shaper, &mut shape, target_stature)?;
        let full = shaper.shape(&shape)?;
        let person = Person {
            index,
            sex,
            age_years,
            shape: shape.clone(),
            target_stature,
            stature: reached,
        };
        let SyntheticPerson {
            mesh, canonical, ..
        } = self.people.pose_shaped(person, full, pose)?;
        let stature = canonical.bounds().map_or(0.0, |b| b.max.y - b.min.y);
        Ok(TrainingSubject {
            person: TrainingPerson {
                index,
                sex,
                age_years,
                shape,
                target_stature,
                stature,
                target_bmi,
                bmi: bmi_of(&canonical, stature),
                fat: solved.fat,
                pose_kind,
                pose,
            },
            mesh,
            canonical,
        })
    }

    /// 6-12 symmetric girth / scale modifiers (module docs).
    fn draw_details(&self, rng: &mut ChaCha8Rng) -> Vec<(String, f32)> {
        let count = rng.random_range(6..=12usize);
        let mut chosen: Vec<(String, f32)> = Vec::new();
        let mut attempts = 0;
        while chosen.len() < count && !self.details.is_empty() && attempts < 1000 {
            attempts += 1;
            let name = &self.details[rng.random_range(0..self.details.len())];
            if chosen.iter().any(|(n, _)| n == name) {
                continue;
            }
            let value = normal(rng, 0.0, 0.3).clamp(-1.0, 1.0) as f32;
            if let Some(twin) = mirror(name).filter(|t| self.details.contains(t)) {
                if chosen.iter().any(|(n, _)| *n == twin) {
                    continue;
                }
                chosen.push((twin, value));
            }
            chosen.push((name.clone(), value));
        }
        chosen
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_keyed_by_seed_and_index_and_salted() {
        let a: u64 = person_rng(3, 1).random();
        assert_eq!(a, person_rng(3, 1).random::<u64>());
        assert_ne!(a, person_rng(3, 2).random::<u64>());
        assert_ne!(a, person_rng(4, 1).random::<u64>());
        assert_ne!(a, ChaCha8Rng::seed_from_u64(3).random::<u64>());
    }

    #[test]
    fn bmi_draws_have_the_survey_moments_within_the_truncation() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let n = 20_000;
        let v: Vec<f64> = (0..n)
            .map(|_| log_normal(&mut rng, NHANES_FEMALE_BMI, 16.0, 52.0))
            .collect();
        let mean = v.iter().sum::<f64>() / n as f64;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        // Truncation at 52 trims the tail a little.
        assert!((mean - 29.9).abs() < 0.5, "{mean}");
        assert!((sd - 7.6).abs() < 0.8, "{sd}");
        assert!(v.iter().all(|x| (16.0..=52.0).contains(x)));
        assert!(v.iter().filter(|&&x| x > 45.0).count() > n / 100);
    }
}
