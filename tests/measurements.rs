//! The full measurement set (`measure::body`, docs/measurements.md v2) on
//! the template and on seeded synthetic bodies. Needs
//! `fixtures/makehuman/fetch` (or `$SCANBOOTH_MAKEHUMAN_DIR`); fails loudly
//! when the cache is missing.

use scanbooth::body::assets::Assets;
use scanbooth::body::macros::MacroParams;
use scanbooth::body::population::{PopulationOptions, make_person, population_detail_modifiers};
use scanbooth::body::shape::{ShapeParams, Shaper};
use scanbooth::geom::TriMesh;
use scanbooth::measure::body::{Side, girth_around, measure_body, measure_side};
use scanbooth::measure::girth::{buttock_girth, waist_girth};
use scanbooth::measure::landmarks::{committed, derive_all};
use scanbooth::measure::slice::{Plane, hull_perimeter, slice_mesh};
use std::sync::OnceLock;

fn shaper() -> &'static Shaper {
    static S: OnceLock<Shaper> = OnceLock::new();
    S.get_or_init(|| {
        let assets = Assets::locate()
            .expect("MakeHuman assets missing: run `fixtures/makehuman/fetch` first");
        Shaper::new(&assets).unwrap()
    })
}

fn grounded(params: &ShapeParams) -> TriMesh {
    let s = shaper();
    let full = s.shape_grounded(params).unwrap();
    s.template().body_mesh(&full).unwrap()
}

#[test]
fn landmark_rules_rederive_the_committed_constants() {
    let t = shaper().template();
    let derived = derive_all(t);
    for ((name, got), (cname, want)) in derived.iter().zip(committed()) {
        assert_eq!(*name, cname);
        assert_eq!(got.as_ref(), Some(&want), "landmark {name}");
    }
}

#[test]
fn asset_free_girths_equal_the_template_path() {
    let t = shaper().template();
    let full = t.full_positions();
    let body = t.base_body_mesh();
    let m = measure_body(&body).unwrap();
    let w = waist_girth(t, full).unwrap().girth;
    let h = buttock_girth(t, full).unwrap().girth;
    assert_eq!(m.get("waist_girth").unwrap().value_m, w);
    assert_eq!(m.get("hip_girth").unwrap().value_m, h);
    // Version 1's base-mesh figures (784.1 / 954.7 mm) did not move.
    assert!((w * 1e3 - 784.1).abs() < 0.05, "{w}");
    assert!((h * 1e3 - 954.7).abs() < 0.05, "{h}");
}

/// Independent checks on seeded population bodies: stature = max y −
/// floor, a girth at the landmark equals a brute-force slice at the same
/// plane (the largest hull through the torso's x range), values in adult
/// ranges.
#[test]
fn population_bodies_have_plausible_checked_measurements() {
    let s = shaper();
    let opts = PopulationOptions {
        seed: 77,
        ..Default::default()
    };
    let details = population_detail_modifiers(s.detail_names());
    let ranges: [(&str, f64, f64); 15] = [
        ("stature", 1.40, 2.05),
        ("crotch_height", 0.60, 0.95),
        ("chest_girth", 0.70, 1.40),
        ("under_bust_girth", 0.60, 1.30),
        ("waist_girth", 0.55, 1.35),
        ("hip_girth", 0.75, 1.40),
        ("neck_girth", 0.28, 0.56), // see docs: ours runs high (the plane catches the trapezius)
        ("thigh_girth", 0.40, 0.80),
        ("knee_girth", 0.28, 0.50),
        ("calf_girth", 0.26, 0.50),
        ("upper_arm_girth", 0.20, 0.45),
        ("wrist_girth", 0.12, 0.22),
        ("arm_length", 0.45, 0.75),
        ("shoulder_width", 0.28, 0.48),
        ("back_length", 0.33, 0.55),
    ];
    for i in 0..6 {
        let p = make_person(s, &opts, i, &details).unwrap();
        let mesh = grounded(&p.shape);
        let m = measure_body(&mesh).unwrap();
        assert_eq!(m.definitions_version, 2);
        assert_eq!(m.measurements.len(), 15);
        for (id, lo, hi) in ranges {
            let v = m.get(id).unwrap().value_m;
            assert!(v.is_finite() && v > lo && v < hi, "person {i}: {id} = {v}");
        }
        let top = mesh
            .positions
            .iter()
            .map(|p| f64::from(p.y))
            .fold(f64::MIN, f64::max);
        assert!((m.get("stature").unwrap().value_m - top).abs() < 1e-6);
        // Brute force: the waist plane's loops, the one whose x range
        // contains x = 0 with the largest hull.
        let navel = mesh.positions[scanbooth::measure::girth::OMPHALION_VERTEX as usize];
        let plane = Plane::horizontal(f64::from(navel.y)).unwrap();
        let brute = slice_mesh(&mesh, &plane)
            .unwrap()
            .iter()
            .filter(|l| {
                l.closed && l.points.iter().any(|q| q.x < 0.0) && l.points.iter().any(|q| q.x > 0.0)
            })
            .map(|l| hull_perimeter(l, &plane))
            .fold(0.0, f64::max);
        assert!((m.get("waist_girth").unwrap().value_m - brute).abs() < 1e-9);
    }
}

#[test]
fn symmetric_body_gives_equal_left_and_right() {
    let mesh = grounded(&ShapeParams {
        macros: MacroParams::default(),
        ..Default::default()
    });
    let r = measure_side(&mesh, Side::Right).unwrap();
    let l = measure_side(&mesh, Side::Left).unwrap();
    for ((id, a), (_, b)) in r.iter().zip(&l) {
        assert!((a - b).abs() < 1e-4, "{id}: right {a} left {b}");
    }
}

#[test]
fn heavier_person_has_larger_trunk_and_thigh_girths() {
    let at = |w: f32| {
        let macros = MacroParams {
            muscle: 0.2,
            weight: w,
            ..MacroParams::default()
        };
        measure_body(&grounded(&ShapeParams {
            macros,
            ..Default::default()
        }))
        .unwrap()
    };
    let (thin, heavy) = (at(0.3), at(0.9));
    for id in ["waist_girth", "hip_girth", "thigh_girth"] {
        let (a, b) = (
            thin.get(id).unwrap().value_m,
            heavy.get(id).unwrap().value_m,
        );
        assert!(b > a + 0.01, "{id}: {a} → {b}");
    }
}

#[test]
fn bad_meshes_are_errors_naming_the_field() {
    let t = shaper().template();
    let mut body = t.base_body_mesh();
    let short = TriMesh::new(body.positions[..100].to_vec(), vec![]);
    let msg = measure_body(&short).unwrap_err().to_string();
    assert!(
        msg.contains("got 100 vertices") && msg.contains("13380"),
        "{msg}"
    );
    body.positions[42].y = f32::NAN;
    let msg = measure_body(&body).unwrap_err().to_string();
    assert!(
        msg.contains("positions[42]") && msg.contains("finite"),
        "{msg}"
    );
    // A plane that misses the body: no loop, the error names the girth.
    let far = Plane::horizontal(10.0).unwrap();
    let msg = girth_around(
        &t.base_body_mesh(),
        &far,
        glam::DVec3::new(0.0, 10.0, 0.0),
        "neck girth",
    )
    .unwrap_err()
    .to_string();
    assert!(msg.contains("neck girth"), "{msg}");
}

/// The fixture people (src/synth/fixtures.rs) in the canonical pose: the
/// figures of docs/measurements.md; each within the adult ranges.
#[test]
fn fixture_people_figures() {
    use scanbooth::synth::fixtures::{FIXTURE_POPULATION_SEED, PERSON_FIXTURES};
    let s = shaper();
    let opts = PopulationOptions {
        seed: FIXTURE_POPULATION_SEED,
        ..Default::default()
    };
    let details = population_detail_modifiers(s.detail_names());
    for (name, _, index) in PERSON_FIXTURES {
        let p = make_person(s, &opts, index, &details).unwrap();
        let m = measure_body(&grounded(&p.shape)).unwrap();
        let row: Vec<String> = m
            .measurements
            .iter()
            .map(|x| format!("{} {:.1}", x.id, x.value_m * 1e3))
            .collect();
        eprintln!("{name}: {}", row.join(", "));
        assert!(
            m.measurements
                .iter()
                .all(|x| x.value_m > 0.1 && x.value_m < 2.1)
        );
    }
}
