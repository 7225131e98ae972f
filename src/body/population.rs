//! A seeded population of realistic adult bodies.
//!
//! Each person is drawn in two steps:
//!
//! 1. **Macro and detail values.** Sex (female with probability
//!    `female_fraction`); gender value near 0 (female) or 1 (male), |N(0, 0.08)|
//!    from the end; age uniform in `age_years` (converted with
//!    [`age_value`]); muscle and weight from [`MacroDraw`]s (defaults:
//!    muscle |N(0, 0.08)|, weight N(0.66, 0.22) for women and N(0.58, 0.21)
//!    for men, folded into [0, 1]; [`DEFAULT_MUSCLE`] says why),
//!    proportions ~ N(0.5, 0.12) clamped to [0, 1]; race shares uniform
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

/// A macro value drawn from a normal N(`mean`, `sd`) folded into [0, 1]:
/// reflected at 0 (−v → v) and at 1 (1 + v → 1 − v), so a mean of 0 gives a
/// half-normal and the share beyond an end lands near it instead of piling
/// up on it. Unitless (macro values).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MacroDraw {
    /// Mean of the normal before folding.
    pub mean: f64,
    /// Standard deviation of the normal before folding.
    pub sd: f64,
}

/// Default muscle draw: |N(0, 0.08)| (mean 0.064). In the MakeHuman assets the
/// weight macro changes the torso mostly through the `minmuscle-*weight`
/// targets: at muscle 0 a 1.60 m woman's waist (omphalion) / buttock girth
/// goes 531 / 692 mm (weight 0) → 785 / 987 (0.5) → 1168 / 1195 mm (1), at
/// muscle 0.5 only 639 / 840 → 795 / 985 mm, at muscle 1 634 / 824 →
/// 653 / 863 mm; a man of 1.74 m at muscle 0: 543 / 760 → 920 / 1022 →
/// 1290 / 1283 mm. Girths like NHANES adults' (docs/measurements.md) need the
/// full weight axis, hence muscle near 0.
pub const DEFAULT_MUSCLE: MacroDraw = MacroDraw {
    mean: 0.0,
    sd: 0.08,
};
/// Default female weight draw: N(0.66, 0.22) folded into [0, 1]. With
/// [`DEFAULT_MUSCLE`] it gives waist / buttock girth means within 0.3 SD of
/// the NHANES adult women within MakeHuman's reach (docs/measurements.md). The
/// girths grow convexly with the weight macro at low muscle, so a normal
/// weight draw already gives them a right skew like BMI's.
pub const DEFAULT_FEMALE_WEIGHT: MacroDraw = MacroDraw {
    mean: 0.66,
    sd: 0.22,
};
/// Default male weight draw: N(0.58, 0.21) folded into [0, 1] (for men the
/// waist comes out 0.2-0.35 SD low and the buttock girth 0.15-0.35 SD high:
/// MakeHuman's waist/hip ratio at low muscle is below the survey's).
pub const DEFAULT_MALE_WEIGHT: MacroDraw = MacroDraw {
    mean: 0.58,
    sd: 0.21,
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
    /// Muscle macro draw (both sexes).
    pub muscle: MacroDraw,
    /// Weight macro draw of women.
    pub female_weight: MacroDraw,
    /// Weight macro draw of men.
    pub male_weight: MacroDraw,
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
            muscle: DEFAULT_MUSCLE,
            female_weight: DEFAULT_FEMALE_WEIGHT,
            male_weight: DEFAULT_MALE_WEIGHT,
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
pub fn mirror(name: &str) -> Option<String> {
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

/// A [`MacroDraw`]: a normal draw folded into [0, 1].
fn folded(rng: &mut ChaCha8Rng, draw: MacroDraw) -> f64 {
    let v = Normal::new(draw.mean, draw.sd).map_or(draw.mean, |d| d.sample(rng));
    fold_unit(v)
}

/// Reflects `v` into [0, 1] at both ends (repeatedly: the fold has period 2).
fn fold_unit(v: f64) -> f64 {
    if !v.is_finite() {
        return 0.5;
    }
    let r = v.rem_euclid(2.0);
    if r > 1.0 { 2.0 - r } else { r }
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
        muscle: folded(&mut rng, options.muscle) as f32,
        weight: folded(
            &mut rng,
            match sex {
                Sex::Female => options.female_weight,
                Sex::Male => options.male_weight,
            },
        ) as f32,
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
    fn fold_reflects_into_the_unit_interval() {
        assert_eq!(fold_unit(0.25), 0.25);
        assert_eq!(fold_unit(-0.25), 0.25);
        assert_eq!(fold_unit(1.25), 0.75);
        assert_eq!(fold_unit(2.25), 0.25);
        assert_eq!(fold_unit(-1.25), 0.75);
        assert_eq!(fold_unit(1.0), 1.0);
        assert_eq!(fold_unit(f64::NAN), 0.5);
        // Half-normal: a fold at 0 of N(0, 0.1) has mean 0.1·√(2/π).
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = 20_000;
        let m: f64 = (0..n)
            .map(|_| folded(&mut rng, MacroDraw { mean: 0.0, sd: 0.1 }))
            .sum::<f64>()
            / f64::from(n);
        let expected = 0.1 * (2.0 / std::f64::consts::PI).sqrt();
        assert!((m - expected).abs() < 0.002, "{m} vs {expected}");
    }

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
