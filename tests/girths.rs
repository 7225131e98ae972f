//! Waist (omphalion) and buttock girths (`measure::girth`) on the template
//! and on the synthetic population, against NHANES 2017-March 2020 adults
//! (docs/measurements.md, "Against NHANES").
//!
//! Needs `fixtures/makehuman/fetch` (or `$SCANBOOTH_MAKEHUMAN_DIR`); fails
//! loudly when the cache is missing.

use scanbooth::body::assets::Assets;
use scanbooth::body::macros::{MacroParams, age_value};
use scanbooth::body::population::{PopulationOptions, Sex, generate_population, solve_height};
use scanbooth::body::rig::RigFile;
use scanbooth::body::shape::ShapeParams;
use scanbooth::body::shape::Shaper;
use scanbooth::body::weights::SkinWeights;
use scanbooth::measure::girth::{
    CROTCH_VERTEX, Girth, HIP_SEARCH_STEP, OMPHALION_VERTEX, buttock_girth, buttock_search_range,
    find_crotch, find_omphalion, waist_girth,
};
use std::sync::OnceLock;

struct World {
    shaper: Shaper,
    weights: SkinWeights,
    bone_names: Vec<String>,
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let assets = Assets::locate()
            .expect("MakeHuman assets missing: run `fixtures/makehuman/fetch` first");
        let shaper = Shaper::new(&assets).unwrap();
        let rig = RigFile::load(&assets.rig_json("cmu_mb")).unwrap();
        let bone_names: Vec<String> = rig.bones.iter().map(|b| b.name.clone()).collect();
        let names: Vec<&str> = bone_names.iter().map(String::as_str).collect();
        let weights = SkinWeights::load(
            &assets.weights_json("cmu_mb"),
            shaper.template().full_to_body(),
            &names,
        )
        .unwrap();
        World {
            shaper,
            weights,
            bone_names,
        }
    })
}

/// The skin vertices of the torso loop whose strongest cmu_mb bone is an
/// arm, hand or finger bone (must be none).
fn arm_vertices(g: &Girth) -> Vec<(u32, String)> {
    let w = world();
    g.torso
        .edge_vertices()
        .into_iter()
        .filter_map(|v| {
            let top = w
                .weights
                .vertex(v as usize)
                .iter()
                .max_by(|a, b| a.weight.total_cmp(&b.weight))?;
            let name = &w.bone_names[top.bone as usize];
            ["Arm", "Hand", "Finger", "Thumb"]
                .iter()
                .any(|k| name.contains(k))
                .then(|| (v, name.clone()))
        })
        .collect()
}

/// Diameter (m) of the loop's points: a convex closed curve of diameter D
/// has perimeter between 2D and πD.
fn diameter(g: &Girth) -> f64 {
    let p = &g.torso.points;
    let mut d = 0.0f64;
    for a in p {
        for b in p {
            d = d.max(a.distance(*b));
        }
    }
    d
}

#[test]
fn landmarks_are_rederived_from_the_template() {
    let t = world().shaper.template();
    assert_eq!(find_omphalion(t), Some(OMPHALION_VERTEX));
    assert_eq!(find_crotch(t), Some(CROTCH_VERTEX));
}

#[test]
fn base_body_girths_keep_only_the_torso() {
    let w = world();
    let t = w.shaper.template();
    let full = t.full_positions();
    let waist = waist_girth(t, full).unwrap();
    let hip = buttock_girth(t, full).unwrap();
    let (lo, hi) = t.body_y_range(full).unwrap();
    eprintln!(
        "base mesh (stature {:.1} mm): waist {:.1} mm at {:.1} mm above the soles ({} other loops), buttock {:.1} mm at {:.1} mm ({} other loops)",
        (hi - lo) * 1e3,
        waist.girth * 1e3,
        (waist.plane.point.y - f64::from(lo)) * 1e3,
        waist.other_loops,
        hip.girth * 1e3,
        (hip.plane.point.y - f64::from(lo)) * 1e3,
        hip.other_loops
    );
    // The navel plane also cuts both hands (they hang below it in the rest
    // pose): two more loops, and the torso loop has none of their vertices.
    assert!(waist.other_loops >= 2, "{}", waist.other_loops);
    for g in [&waist, &hip] {
        assert!(g.torso.closed);
        assert_eq!(arm_vertices(g), Vec::new());
        let d = diameter(g);
        assert!(
            g.girth > 2.0 * d && g.girth < std::f64::consts::PI * d,
            "{} {d}",
            g.girth
        );
        // A tape is never longer than the loop it bridges.
        assert!(g.girth <= g.torso.length() + 1e-9);
    }
    // The buttock level is below the navel.
    assert!(hip.plane.point.y < waist.plane.point.y);
    let bad = scanbooth::measure::girth::waist_girth(t, &full[..100])
        .unwrap_err()
        .to_string();
    assert!(
        bad.contains("waist circumference") && bad.contains("got 100 positions"),
        "{bad}"
    );
}

fn mean_sd(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (
        m,
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt(),
    )
}

/// Linear-interpolation percentile (numpy's default), `p` in percent.
fn percentile(x: &[f64], p: f64) -> f64 {
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let pos = p / 100.0 * (v.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos.fract());
    let next = v.get(i + 1).copied().unwrap_or(v[i]);
    v[i] + f * (next - v[i])
}

/// A population mean must lie within this many reference SDs of the
/// reference mean.
const MEAN_TOL_SD: f64 = 0.5;
/// A population SD must lie within this factor of the reference SD.
const SD_FACTOR: f64 = 1.3;

fn correlation(x: &[f64], y: &[f64]) -> f64 {
    let (mx, sx) = mean_sd(x);
    let (my, sy) = mean_sd(y);
    let n = x.len() as f64;
    x.iter()
        .zip(y)
        .map(|(a, b)| (a - mx) * (b - my))
        .sum::<f64>()
        / ((n - 1.0) * sx * sy)
}

/// Mean and sample SD of one girth in a reference sample (mm).
#[derive(Debug, Clone, Copy)]
struct Ref {
    mean: f64,
    sd: f64,
}

/// Waist and hip of one sex in a reference sample (mm).
#[derive(Debug, Clone, Copy)]
struct GirthRef {
    n: usize,
    waist: Ref,
    hip: Ref,
}

const fn r(mean: f64, sd: f64) -> Ref {
    Ref { mean, sd }
}

// NHANES 2017-March 2020 pre-pandemic body measures (P_BMX), adults >= 18,
// complete cases, as published in gagolews/teaching-data
// marek/nhanes_adult_{female,male}_bmx_2020.csv (public domain, CDC);
// unweighted statistics computed by us (sample SD). Waist BMXWAIST is taken
// at the iliac crest, hip BMXHIP at the buttocks (docs/measurements.md).
/// All adults: women.
const NHANES_ALL_F: GirthRef = GirthRef {
    n: 4221,
    waist: r(984.9, 174.0),
    hip: r(1091.8, 156.2),
};
/// All adults: men.
const NHANES_ALL_M: GirthRef = GirthRef {
    n: 4081,
    waist: r(1017.9, 165.4),
    hip: r(1045.0, 122.1),
};
/// Stature within ±1 SD and BMI < 30: women.
const NHANES_BMI30_F: GirthRef = GirthRef {
    n: 1598,
    waist: r(866.8, 101.6),
    hip: r(987.2, 73.9),
};
/// Stature within ±1 SD and BMI < 30: men.
const NHANES_BMI30_M: GirthRef = GirthRef {
    n: 1722,
    waist: r(920.4, 103.8),
    hip: r(977.0, 61.0),
};
/// The target: adults whose waist and hip are both within MakeHuman's reach,
/// i.e. not above the girths of the heaviest body of that sex
/// ([`HEAVIEST_F`]: waist <= 1168 mm and hip <= 1195 mm): 76.3 % of the women.
const NHANES_REACH_F: GirthRef = GirthRef {
    n: 3222,
    waist: r(915.1, 119.8),
    hip: r(1023.3, 91.4),
};
/// The target for men ([`HEAVIEST_M`]: waist <= 1290 mm, hip <= 1283 mm):
/// 92.9 % of the men.
const NHANES_REACH_M: GirthRef = GirthRef {
    n: 3791,
    waist: r(991.1, 137.1),
    hip: r(1023.6, 93.8),
};
/// (waist, buttock) in mm of the heaviest female body: muscle 0, weight 1,
/// age 25, stature 1.60 m, no details (the cut of [`NHANES_REACH_F`]).
const HEAVIEST_F: (f64, f64) = (1168.0, 1195.0);
/// The same for a man of 1.74 m (the cut of [`NHANES_REACH_M`], taken with v1's 1283 mm
/// buttock girth; v2's skin hip-joint proxy gives 1279.9 mm, docs/measurements.md).
const HEAVIEST_M: (f64, f64) = (1290.0, 1280.0);

#[test]
fn heaviest_bodies_set_the_reach_of_the_reference() {
    let w = world();
    let t = w.shaper.template();
    for (gender, stature, (waist, hip)) in [(0.0f32, 1.60f32, HEAVIEST_F), (1.0, 1.74, HEAVIEST_M)]
    {
        let mut s = ShapeParams {
            macros: MacroParams {
                gender,
                age: age_value(25.0).unwrap(),
                muscle: 0.0,
                weight: 1.0,
                ..Default::default()
            },
            details: vec![],
        };
        let reached = solve_height(&w.shaper, &mut s, stature).unwrap();
        assert!((reached - stature).abs() < 1e-4);
        let full = w.shaper.shape(&s).unwrap();
        let wg = waist_girth(t, &full).unwrap().girth * 1e3;
        let hg = buttock_girth(t, &full).unwrap().girth * 1e3;
        eprintln!("heaviest, gender {gender}: waist {wg:.1} mm, buttock {hg:.1} mm");
        assert!((wg - waist).abs() < 1.0, "waist {wg} vs {waist}");
        assert!((hg - hip).abs() < 1.0, "buttock {hg} vs {hip}");
    }
}

#[test]
fn population_girths_match_nhanes_within_reach() {
    let w = world();
    let t = w.shaper.template();
    // The seed and options of the stature check (tests/population.rs), more
    // people: 200 (about 100 per sex, a standard error of 0.1 reference SD).
    let people = generate_population(
        &w.shaper,
        &PopulationOptions {
            seed: 2026,
            ..Default::default()
        },
        200,
    )
    .unwrap();
    for (sex, target, all, bmi30) in [
        (Sex::Female, NHANES_REACH_F, NHANES_ALL_F, NHANES_BMI30_F),
        (Sex::Male, NHANES_REACH_M, NHANES_ALL_M, NHANES_BMI30_M),
    ] {
        let mut waist = Vec::new();
        let mut hip = Vec::new();
        let mut weight = Vec::new();
        let mut at_end = 0;
        for p in people.iter().filter(|p| p.sex == sex) {
            let full = w.shaper.shape(&p.shape).unwrap();
            let wg = waist_girth(t, &full).unwrap();
            let hg = buttock_girth(t, &full).unwrap();
            // Where the buttock level fell in its search range.
            let cube_y = |g: &str| {
                let v = t.group_vertices(g).unwrap();
                v.iter()
                    .map(|&i| f64::from(full[i as usize].y))
                    .sum::<f64>()
                    / v.len() as f64
            };
            let (bottom, top) = buttock_search_range(
                f64::from(full[CROTCH_VERTEX as usize].y),
                0.5 * (cube_y("joint-l-upper-leg") + cube_y("joint-r-upper-leg")),
                f64::from(full[OMPHALION_VERTEX as usize].y),
            );
            let y = hg.plane.point.y;
            if y < bottom + 1e-9 || y > top - HIP_SEARCH_STEP {
                at_end += 1;
                // Only at the top end, and only on heavy bodies (below).
                assert!(
                    y > top - HIP_SEARCH_STEP && p.shape.macros.weight > 0.8,
                    "person {}: buttock level at an end, weight {}",
                    p.index,
                    p.shape.macros.weight
                );
                eprintln!(
                    "person {} ({sex:?}, muscle {:.3}, weight {:.3}): buttock level {:.1} mm, search range {:.1}..{:.1} mm (from the crotch)",
                    p.index,
                    p.shape.macros.muscle,
                    p.shape.macros.weight,
                    (y - bottom) * 1e3 + 10.0,
                    10.0,
                    (top - bottom) * 1e3 + 10.0
                );
            }
            for g in [&wg, &hg] {
                assert_eq!(arm_vertices(g), Vec::new(), "person {}", p.index);
            }
            waist.push(wg.girth * 1e3);
            hip.push(hg.girth * 1e3);
            weight.push(f64::from(p.shape.macros.weight));
        }
        let (wm, ws) = mean_sd(&waist);
        let (hm, hs) = mean_sd(&hip);
        let rw = correlation(&weight, &waist);
        let rh = correlation(&weight, &hip);
        // Least-squares slope (mm per unit of the weight macro).
        let sd_weight = mean_sd(&weight).1;
        eprintln!(
            "{sex:?}: n = {}, waist (omphalion) {wm:.1} ± {ws:.1} mm, buttock {hm:.1} ± {hs:.1} mm; \
             against the weight macro (SD {sd_weight:.3}): waist r = {rw:.2}, slope {:.0} mm, buttock r = {rh:.2}, slope {:.0} mm; \
             buttock level at an end of its search range: {at_end}; P5/P50/P95 waist {:.0}/{:.0}/{:.0}, buttock {:.0}/{:.0}/{:.0} mm\n  \
             NHANES within reach (n = {}): waist {:.1} ± {:.1}, hip {:.1} ± {:.1}; all adults (n = {}): {:.1} ± {:.1}, {:.1} ± {:.1}; \
             BMI < 30 (n = {}): {:.1} ± {:.1}, {:.1} ± {:.1}; ours in reference SDs: waist mean {:+.2}, SD ×{:.2}, hip mean {:+.2}, SD ×{:.2}",
            waist.len(),
            rw * ws / sd_weight,
            rh * hs / sd_weight,
            percentile(&waist, 5.0),
            percentile(&waist, 50.0),
            percentile(&waist, 95.0),
            percentile(&hip, 5.0),
            percentile(&hip, 50.0),
            percentile(&hip, 95.0),
            target.n,
            target.waist.mean,
            target.waist.sd,
            target.hip.mean,
            target.hip.sd,
            all.n,
            all.waist.mean,
            all.waist.sd,
            all.hip.mean,
            all.hip.sd,
            bmi30.n,
            bmi30.waist.mean,
            bmi30.waist.sd,
            bmi30.hip.mean,
            bmi30.hip.sd,
            (wm - target.waist.mean) / target.waist.sd,
            ws / target.waist.sd,
            (hm - target.hip.mean) / target.hip.sd,
            hs / target.hip.sd,
        );
        assert!(waist.len() >= 25);
        // The buttock level is a maximum of the protrusion inside its
        // search range, not one of its ends, except on a few of the heaviest
        // bodies (weight macro > 0.8, asserted above; at most 5 % of a sex):
        // at muscle ≈ 0 and weight ≈ 1 the lower back protrudes further than
        // the buttocks, so the furthest-back slice is the range's top
        // (seed 2026: 1 woman of 94, 3 men of 106; docs/measurements.md).
        assert!(at_end * 20 <= waist.len(), "{sex:?}: {at_end} at an end");
        // The weight macro drives both girths.
        assert!(rw > 0.5 && rh > 0.5, "{rw} {rh}");
        // The match (docs/measurements.md says why these bounds).
        for (name, m, s, t) in [("waist", wm, ws, target.waist), ("hip", hm, hs, target.hip)] {
            assert!(
                (m - t.mean).abs() < MEAN_TOL_SD * t.sd,
                "{sex:?} {name}: mean {m:.1} mm vs NHANES within reach {:.1} ± {:.1} mm",
                t.mean,
                t.sd
            );
            assert!(
                s / t.sd < SD_FACTOR && t.sd / s < SD_FACTOR,
                "{sex:?} {name}: SD {s:.1} mm vs NHANES within reach {:.1} mm",
                t.sd
            );
        }
    }
}
