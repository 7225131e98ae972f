//! Body mass index of a synthetic body, and the macro values that give a body
//! a chosen BMI at a chosen stature.
//!
//! **BMI** = mass / stature², the mass from the closed skin's enclosed volume
//! (divergence theorem, [`crate::geom::TriMesh::enclosed_volume`]) at one mean
//! density, [`BODY_DENSITY_KG_M3`]; stature in metres, BMI in kg/m².
//!
//! **Solving for a BMI** ([`solve_bmi`]). MakeHuman's weight macro alone does
//! not reach the heavy end: at muscle 0 a woman at weight 1 has a BMI of about
//! 34, a man about 40; and the muscle macro makes weight act on the limbs
//! rather than the trunk (at muscle 0.6 a woman at weight 1 has a BMI of 22).
//! So the solve walks one path on which the BMI grows, parameter
//! `s ∈ [0, 3]`:
//!
//! | `s` | weight macro | fat modifiers ([`FAT_MODIFIERS`]) | muscle macro |
//! |---|---|---|---|
//! | 0 → 1 | 0 → 1 | 0 | as drawn |
//! | 1 → 2 | 1 | 0 → 1 | as drawn |
//! | 2 → 3 | 1 | 1 | as drawn → 0 |
//!
//! and bisects on `s`, solving the height macro for the stature at every step
//! ([`solve_height`]). With the fat modifiers at full strength and muscle 0 a
//! woman reaches BMI ≈ 45, a man ≈ 52.

use super::assets::BodyError;
use super::population::solve_height;
use super::shape::{ShapeParams, Shaper};
use crate::geom::TriMesh;

/// Mean density of the human body used for mass (kg/m³). Real bodies range
/// from about 1.10 (lean) to 0.98 (obese) g/cm³; one value keeps BMI a
/// function of volume and stature alone.
pub const BODY_DENSITY_KG_M3: f64 = 1010.0;

/// The modifiers a heavy body gets, with the value each reaches at full
/// strength: belly, buttocks, hips, torso depth, thighs, upper arms, double
/// chin. Scaled together to reach a BMI the weight macro alone cannot.
pub const FAT_MODIFIERS: [(&str, f32); 12] = [
    ("stomach/stomach-pregnant-decr|incr", 1.0),
    ("buttocks/buttocks-volume-decr|incr", 0.8),
    ("hip/hip-scale-horiz-decr|incr", 0.6),
    ("hip/hip-scale-depth-decr|incr", 0.6),
    ("torso/torso-scale-horiz-decr|incr", 0.4),
    ("torso/torso-scale-depth-decr|incr", 0.7),
    ("legs/l-upperleg-fat-decr|incr", 1.0),
    ("legs/r-upperleg-fat-decr|incr", 1.0),
    ("arms/l-upperarm-fat-decr|incr", 1.0),
    ("arms/r-upperarm-fat-decr|incr", 1.0),
    ("neck/neck-double-decr|incr", 1.0),
    ("torso/measure-waist-circ-decr|incr", 0.6),
];

/// BMI (kg/m²) of a closed body mesh of stature `stature` (m); 0 for a
/// stature that is not positive.
pub fn bmi_of(body: &TriMesh, stature: f32) -> f64 {
    let h = f64::from(stature);
    if h.is_nan() || h <= 0.0 {
        return 0.0;
    }
    body.enclosed_volume() * BODY_DENSITY_KG_M3 / (h * h)
}

/// Where [`solve_bmi`] ends: the values to set on the shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BmiSolution {
    /// The weight macro.
    pub weight: f32,
    /// Strength of the fat modifiers (0…1).
    pub fat: f32,
    /// The muscle macro.
    pub muscle: f32,
}

impl BmiSolution {
    /// Sets the weight and muscle macros of `shape` and its details to
    /// `details` plus the fat modifiers at this strength.
    pub fn set(&self, shape: &mut ShapeParams, details: &[(String, f32)]) {
        shape.macros.weight = self.weight;
        shape.macros.muscle = self.muscle;
        shape.details = with_fat(details, self.fat);
    }
}

/// The weight macro, fat strength and muscle that give `bmi` at `stature`
/// (module docs) for `shape` (its other macros) with detail modifiers
/// `details`; `steps` bisection steps (10 give the BMI to about 0.01 of the
/// path's range). Returns the nearest reachable point when the BMI is out of
/// reach (the path's start or end).
pub fn solve_bmi(
    shaper: &Shaper,
    shape: &ShapeParams,
    details: &[(String, f32)],
    stature: f32,
    bmi: f64,
    steps: usize,
) -> Result<BmiSolution, BodyError> {
    let template = shaper.template();
    let muscle = shape.macros.muscle;
    let point = |s: f32| -> BmiSolution {
        let s = s.clamp(0.0, 3.0);
        BmiSolution {
            weight: s.min(1.0),
            fat: (s - 1.0).clamp(0.0, 1.0),
            muscle: muscle * (3.0 - s).clamp(0.0, 1.0),
        }
    };
    let bmi_at = |s: f32| -> Result<f64, BodyError> {
        let mut shaped = shape.clone();
        point(s).set(&mut shaped, details);
        let reached = solve_height(shaper, &mut shaped, stature)?;
        let body = template.body_mesh(&shaper.shape(&shaped)?)?;
        Ok(bmi_of(&body, reached))
    };
    let (mut lo, mut hi) = (0.0f32, 3.0f32);
    if bmi_at(lo)? >= bmi {
        return Ok(point(lo));
    }
    if bmi_at(hi)? <= bmi {
        return Ok(point(hi));
    }
    for _ in 0..steps {
        let m = 0.5 * (lo + hi);
        if bmi_at(m)? < bmi {
            lo = m;
        } else {
            hi = m;
        }
    }
    Ok(point(0.5 * (lo + hi)))
}

/// `details` with the fat modifiers added at strength `fat` (summed with any
/// value the modifier already has, clamped to [−1, 1]).
pub fn with_fat(details: &[(String, f32)], fat: f32) -> Vec<(String, f32)> {
    let mut out = details.to_vec();
    if fat.is_nan() || fat <= 0.0 {
        return out;
    }
    for (name, full) in FAT_MODIFIERS {
        let add = full * fat;
        match out.iter_mut().find(|(n, _)| n == name) {
            Some((_, v)) => *v = (*v + add).clamp(-1.0, 1.0),
            None => out.push((name.to_string(), add.clamp(-1.0, 1.0))),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fat_adds_to_what_a_modifier_has_and_clamps() {
        let fat = with_fat(&[("stomach/stomach-pregnant-decr|incr".into(), 0.5)], 0.75);
        assert_eq!(fat.len(), FAT_MODIFIERS.len());
        assert_eq!(fat[0].1, 1.0);
        let neck = fat
            .iter()
            .find(|(n, _)| n == "neck/neck-double-decr|incr")
            .map(|x| x.1);
        assert_eq!(neck, Some(0.75));
        assert_eq!(with_fat(&[], 0.0), vec![]);
    }

    #[test]
    fn bmi_of_a_cube_of_water_like_density() {
        // A 1 m "body" of 0.1 m³: 101 kg at 1010 kg/m³ → BMI 101.
        let s = 0.1f32.cbrt();
        let p: Vec<glam::Vec3> = (0..8)
            .map(|i| {
                glam::Vec3::new(
                    (i & 1) as f32 * s,
                    ((i >> 1) & 1) as f32 * s,
                    ((i >> 2) & 1) as f32 * s,
                )
            })
            .collect();
        let t = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        let cube = TriMesh::new(p, t);
        assert!((bmi_of(&cube, 1.0) - 101.0).abs() < 1e-3);
        assert_eq!(bmi_of(&cube, 0.0), 0.0);
    }
}
