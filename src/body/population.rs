//! A seeded population of realistic adult bodies.
//!
//! Each person is drawn in two steps:
//!
//! 1. **Macro and detail values.** Sex (female with probability
//!    `female_fraction`); gender value near 0 (female) or 1 (male), |N(0, 0.08)|
//!    from the end; age uniform in `age_years` (converted with
//!    [`age_value`]); muscle ~ N(0.5, 0.12), weight ~ N(0.5, 0.15),
//!    proportions ~ N(0.5, 0.12), each clamped to [0, 1]; race shares uniform
//!    and normalised. Then `details_per_body` distinct detail modifiers out
//!    of the shape-changing ones ([`population_detail_modifiers`]), each
//!    ~ N(0, `detail_sigma`) clamped to [−1, 1]; a left/right modifier gets
//!    its mirror twin with the same value, so bodies stay symmetric.
//! 2. **Stature.** A target stature ~ N(mean, sd) of the person's sex,
//!    truncated at ±2.5 sd (ANSUR II, the US Army 2012 anthropometric
//!    survey: women 1628.5 ± 64.2 mm; men 1756 ± 69 mm), and the `height`
//!    macro that gives it is solved for exactly: for fixed other values the
//!    vertex positions are affine in `height` on [0, 0.5] and on [0.5, 1]
//!    (only the `minheight`/`maxheight` target weights depend on it, linearly),
//!    so three shapes (height 0, 0.5, 1) give every stature in closed form,
//!    and bisection on that interpolation finds the value.
//!
//! Units: statures in metres.

use super::assets::BodyError;
use super::macros::{MacroParams, age_value};
use super::shape::{ShapeParams, Shaper};
use glam::Vec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Sex of a generated person (it selects the stature distribution).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sex {
    /// Female.
    Female,
    /// Male.
    Male,
}

/// Stature distribution of one sex (m).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StatureStats {
    /// Mean stature (m).
    pub mean: f64,
    /// Standard deviation (m).
    pub sd: f64,
}

/// ANSUR II female stature: 1628.5 mm, SD 64.2 mm.
pub const ANSUR_FEMALE_STATURE: StatureStats = StatureStats {
    mean: 1.6285,
    sd: 0.0642,
};
/// ANSUR II male stature: 1756 mm, SD 69 mm.
pub const ANSUR_MALE_STATURE: StatureStats = StatureStats {
    mean: 1.756,
    sd: 0.069,
};

/// How to draw a population.
#[derive(Debug, Clone, PartialEq)]
pub struct PopulationOptions {
    /// Seed of the whole population: person `i` depends only on `(seed, i)`.
    pub seed: u64,
    /// Probability that a person is female.
    pub female_fraction: f64,
    /// Age range in years (uniform).
    pub age_years: (f32, f32),
    /// Detail modifiers drawn per body (before mirroring).
    pub details_per_body: usize,
    /// Standard deviation of a detail modifier's value.
    pub detail_sigma: f32,
    /// Female stature distribution.
    pub female_stature: StatureStats,
    /// Male stature distribution.
    pub male_stature: StatureStats,
}

impl Default for PopulationOptions {
    fn default() -> Self {
        PopulationOptions {
            seed: 0,
            female_fraction: 0.5,
            age_years: (20.0, 60.0),
            details_per_body: 6,
            detail_sigma: 0.25,
            female_stature: ANSUR_FEMALE_STATURE,
            male_stature: ANSUR_MALE_STATURE,
        }
    }
}

/// One generated person.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Person {
    /// Index in the population.
    pub index: usize,
    /// Sex.
    pub sex: Sex,
    /// Age (years).
    pub age_years: f32,
    /// Shape parameters (macros with the solved height, details).
    pub shape: ShapeParams,
    /// The stature that was drawn (m).
    pub target_stature: f32,
    /// The stature the shaped body has (m); equals the target unless the
    /// target is outside what the height macro reaches.
    pub stature: f32,
}

/// The detail modifiers a population varies: every modifier of `all` that
/// changes girth, volume or local scale; not the ones that only move a part
/// (`-trans-`, `-move-`) or bend the legs (`valgus`).
pub fn population_detail_modifiers(all: &[String]) -> Vec<String> {
    all.iter()
        .filter(|n| !(n.contains("-trans-") || n.contains("-move") || n.contains("valgus")))
        .cloned()
        .collect()
}

/// The mirror twin of a left/right modifier (`arms/l-upperarm-…` ↔
/// `arms/r-upperarm-…`), if it has one.
fn mirror(name: &str) -> Option<String> {
    let (folder, stem) = name.split_once('/')?;
    if let Some(rest) = stem.strip_prefix("l-") {
        Some(format!("{folder}/r-{rest}"))
    } else {
        stem.strip_prefix("r-")
            .map(|rest| format!("{folder}/l-{rest}"))
    }
}

/// A clamped normal draw.
fn normal_clamped(rng: &mut ChaCha8Rng, mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
    // sd > 0 and finite for every constant used here; a degenerate sd
    // falls back to the mean rather than panicking.
    let v = Normal::new(mean, sd).map_or(mean, |d| d.sample(rng));
    v.clamp(lo, hi)
}

/// Draws person `index` of the population: macro and detail values and the
/// target stature (module docs, step 1). The height is left at 0.5; see
/// [`solve_height`].
pub fn draw_person(
    options: &PopulationOptions,
    index: usize,
    details: &[String],
) -> (Sex, f32, ShapeParams, f32) {
    let mut rng = ChaCha8Rng::seed_from_u64(
        options
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(index as u64),
    );
    let sex = if rng.random_bool(options.female_fraction.clamp(0.0, 1.0)) {
        Sex::Female
    } else {
        Sex::Male
    };
    let off = normal_clamped(&mut rng, 0.0, 0.08, -0.3, 0.3).abs() as f32;
    let gender = match sex {
        Sex::Female => off,
        Sex::Male => 1.0 - off,
    };
    let (a0, a1) = options.age_years;
    let years = if a1 > a0 {
        rng.random_range(a0..a1)
    } else {
        a0
    };
    let age = age_value(years).unwrap_or(0.5);
    let r = [
        rng.random_range(0.05f32..1.0),
        rng.random_range(0.05f32..1.0),
        rng.random_range(0.05f32..1.0),
    ];
    let sum: f32 = r.iter().sum();
    let macros = MacroParams {
        gender,
        age,
        muscle: normal_clamped(&mut rng, 0.5, 0.12, 0.0, 1.0) as f32,
        weight: normal_clamped(&mut rng, 0.5, 0.15, 0.0, 1.0) as f32,
        height: 0.5,
        proportions: normal_clamped(&mut rng, 0.5, 0.12, 0.0, 1.0) as f32,
        african: r[0] / sum,
        asian: r[1] / sum,
        caucasian: r[2] / sum,
    };
    let mut chosen: Vec<(String, f32)> = Vec::new();
    let mut attempts = 0;
    while chosen.len() < options.details_per_body && !details.is_empty() && attempts < 1000 {
        attempts += 1;
        let name = &details[rng.random_range(0..details.len())];
        if chosen.iter().any(|(n, _)| n == name) {
            continue;
        }
        let value =
            normal_clamped(&mut rng, 0.0, f64::from(options.detail_sigma), -1.0, 1.0) as f32;
        if let Some(twin) = mirror(name).filter(|t| details.contains(t)) {
            if chosen.iter().any(|(n, _)| *n == twin) {
                continue;
            }
            chosen.push((twin, value));
        }
        chosen.push((name.clone(), value));
    }
    let stats = match sex {
        Sex::Female => options.female_stature,
        Sex::Male => options.male_stature,
    };
    let z = normal_clamped(&mut rng, 0.0, 1.0, -2.5, 2.5);
    let stature = (stats.mean + z * stats.sd) as f32;
    (
        sex,
        years,
        ShapeParams {
            macros,
            details: chosen,
        },
        stature,
    )
}

/// Skin stature (m) of body positions interpolated between two shapes:
/// `a + t·(b − a)` over the body vertices.
fn stature_between(a: &[Vec3], b: &[Vec3], t: f32, body: &[u32]) -> f32 {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &i in body {
        let (Some(pa), Some(pb)) = (a.get(i as usize), b.get(i as usize)) else {
            continue;
        };
        let y = pa.y + t * (pb.y - pa.y);
        lo = lo.min(y);
        hi = hi.max(y);
    }
    hi - lo
}

/// Sets `shape.macros.height` so that the body's stature is `target` (m),
/// exactly as the module docs say; returns the stature reached (the nearest
/// reachable one when `target` is outside the range of the height macro).
pub fn solve_height(
    shaper: &Shaper,
    shape: &mut ShapeParams,
    target: f32,
) -> Result<f32, BodyError> {
    let body = shaper.template().body_to_full();
    let at = |h: f32| -> Result<Vec<Vec3>, BodyError> {
        let mut s = shape.clone();
        s.macros.height = h;
        shaper.shape(&s)
    };
    let mid = at(0.5)?;
    let mid_stature = stature_between(&mid, &mid, 0.0, body);
    // The half [h0, h1] in which the target lies, with its end shapes a, b.
    let (a, b, h0, h1) = if target >= mid_stature {
        (mid, at(1.0)?, 0.5f32, 1.0f32)
    } else {
        (at(0.0)?, mid, 0.0, 0.5)
    };
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    let s_lo = stature_between(&a, &b, 0.0, body);
    let s_hi = stature_between(&a, &b, 1.0, body);
    let t = if target <= s_lo {
        0.0
    } else if target >= s_hi {
        1.0
    } else {
        for _ in 0..40 {
            let m = 0.5 * (lo + hi);
            if stature_between(&a, &b, m, body) < target {
                lo = m;
            } else {
                hi = m;
            }
        }
        0.5 * (lo + hi)
    };
    shape.macros.height = (h0 + t * (h1 - h0)).clamp(0.0, 1.0);
    Ok(stature_between(&a, &b, t, body))
}

/// Generates `count` people (module docs). Person `i` is the same whatever
/// `count` is.
pub fn generate_population(
    shaper: &Shaper,
    options: &PopulationOptions,
    count: usize,
) -> Result<Vec<Person>, BodyError> {
    let details = population_detail_modifiers(shaper.detail_names());
    (0..count)
        .map(|index| make_person(shaper, options, index, &details))
        .collect()
}

/// Person `index` of the population: [`draw_person`] then [`solve_height`].
/// `details` are the modifiers to vary ([`population_detail_modifiers`]).
pub fn make_person(
    shaper: &Shaper,
    options: &PopulationOptions,
    index: usize,
    details: &[String],
) -> Result<Person, BodyError> {
    let (sex, age_years, mut shape, target_stature) = draw_person(options, index, details);
    let stature = solve_height(shaper, &mut shape, target_stature)?;
    Ok(Person {
        index,
        sex,
        age_years,
        shape,
        target_stature,
        stature,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirror_names() {
        assert_eq!(
            mirror("arms/l-upperarm-fat-decr|incr").as_deref(),
            Some("arms/r-upperarm-fat-decr|incr")
        );
        assert_eq!(
            mirror("legs/r-lowerleg-fat-decr|incr").as_deref(),
            Some("legs/l-lowerleg-fat-decr|incr")
        );
        assert_eq!(mirror("torso/torso-scale-vert-decr|incr"), None);
    }

    #[test]
    fn draws_are_seeded_and_independent_of_count() {
        let details: Vec<String> = [
            "arms/l-upperarm-fat-decr|incr",
            "arms/r-upperarm-fat-decr|incr",
            "hip/hip-scale-horiz-decr|incr",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let o = PopulationOptions {
            seed: 7,
            details_per_body: 2,
            ..Default::default()
        };
        let a = draw_person(&o, 3, &details);
        let b = draw_person(&o, 3, &details);
        assert_eq!(a, b);
        let c = draw_person(
            &PopulationOptions {
                seed: 8,
                ..o.clone()
            },
            3,
            &details,
        );
        assert_ne!(a, c);
        // A left modifier always comes with its right twin at the same value.
        for i in 0..50 {
            let (_, _, shape, _) = draw_person(&o, i, &details);
            let l = shape.details.iter().find(|(n, _)| n.contains("/l-"));
            let r = shape.details.iter().find(|(n, _)| n.contains("/r-"));
            assert_eq!(l.map(|x| x.1), r.map(|x| x.1));
            shape.macros.validate().unwrap();
        }
    }
}
