//! The MakeHuman template and shape synthesis on the real assets (fetched by
//! `fixtures/makehuman/fetch`; these tests fail, not skip, without them):
//! template counts, units and orientation, target files, the macro rule at
//! corner and mid values, and shaping.
use flate2::Compression;
use flate2::write::GzEncoder;
use glam::Vec3;
use scanbooth::body::assets::{Assets, BodyError};
use scanbooth::body::macros::{MacroFamily, MacroParams, check_macro_json};
use scanbooth::body::shape::{ShapeParams, Shaper};
use scanbooth::body::target::{Target, TargetCache};
use std::collections::{HashMap, HashSet};
use std::io::Write;
use std::sync::OnceLock;

fn assets() -> Assets {
    Assets::locate().unwrap_or_else(|e| panic!("{e}"))
}

/// One shaper for the whole file, so each target is read once.
fn shaper() -> &'static Shaper {
    static SHAPER: OnceLock<Shaper> = OnceLock::new();
    SHAPER.get_or_init(|| Shaper::new(&assets()).unwrap_or_else(|e| panic!("{e}")))
}

fn weights(p: &MacroParams) -> HashMap<String, f32> {
    p.target_weights().unwrap().into_iter().collect()
}

fn family_sum(w: &HashMap<String, f32>, family: MacroFamily) -> f64 {
    w.iter()
        .filter(|(k, _)| MacroFamily::of(k) == Some(family))
        .map(|(_, v)| *v as f64)
        .sum()
}

fn stature(p: &ShapeParams) -> f32 {
    let s = shaper();
    s.template().stature(&s.shape(p).unwrap()).unwrap()
}

fn adult(gender: f32, height: f32) -> ShapeParams {
    ShapeParams {
        macros: MacroParams {
            gender,
            height,
            ..Default::default()
        },
        details: vec![],
    }
}

fn write_gz(path: &std::path::Path, text: &str) {
    let mut enc = GzEncoder::new(Vec::new(), Compression::fast());
    enc.write_all(text.as_bytes()).unwrap();
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, enc.finish().unwrap()).unwrap();
}

#[test]
fn template_counts_and_index_maps() {
    let t = shaper().template();
    assert_eq!(t.full_vertex_count(), 19158);
    assert_eq!(t.body_vertex_count(), 13380);
    // 13378 quads, fan-triangulated.
    assert_eq!(t.body_triangles().len(), 26756);
    // The body vertices are exactly the full indices 0..13380.
    assert!(
        t.body_to_full()
            .iter()
            .enumerate()
            .all(|(b, &f)| b as u32 == f)
    );
    assert_eq!(t.full_to_body()[13379], Some(13379));
    assert_eq!(t.full_to_body()[13380], None);
    let joints: Vec<&str> = t
        .group_names()
        .into_iter()
        .filter(|n| n.starts_with("joint-"))
        .collect();
    assert!(joints.len() > 100, "{} joint groups", joints.len());
    let knee = t.group_vertices("joint-l-knee").expect("joint-l-knee");
    assert_eq!(knee.len(), 8, "a joint cube has 8 vertices");
    assert!(knee.iter().all(|&v| v >= 13380), "joint cubes are helpers");
}

#[test]
fn template_is_closed_consistently_oriented_and_outward() {
    let t = shaper().template();
    let mesh = t.base_body_mesh();
    let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
    for tri in &mesh.triangles {
        for k in 0..3 {
            *directed.entry((tri[k], tri[(k + 1) % 3])).or_default() += 1;
        }
    }
    // Closed and consistently oriented: each directed edge once, and its
    // reverse exists.
    let boundary = directed
        .keys()
        .filter(|(a, b)| !directed.contains_key(&(*b, *a)))
        .count();
    assert_eq!(boundary, 0, "boundary edges");
    assert!(
        directed.values().all(|&c| c == 1),
        "an edge used twice in one direction"
    );
    // Outward normals: the divergence-theorem volume is positive.
    let volume: f64 = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize].as_dvec3());
            a.dot(b.cross(c)) / 6.0
        })
        .sum();
    assert!((0.04..0.12).contains(&volume), "volume {volume} m³");
}

#[test]
fn template_units_orientation_and_default_stature() {
    let s = shaper();
    let (lo, hi) = s
        .template()
        .body_y_range(s.template().full_positions())
        .unwrap();
    // MakeHuman's base mesh is centred near the origin: soles about -0.82 m,
    // crown about +0.85 m.
    assert!(
        (-0.9..-0.75).contains(&lo) && (0.78..0.92).contains(&hi),
        "y {lo}..{hi}"
    );
    let h = stature(&ShapeParams::default());
    assert!((1.5..2.0).contains(&h), "default stature {h} m");
    // Head up (+Y): the highest body vertex is near x = 0, the hands are not.
    let full = s.template().full_positions();
    let top = (0..13380)
        .max_by(|&a, &b| full[a].y.total_cmp(&full[b].y))
        .unwrap();
    assert!(full[top].x.abs() < 0.05, "{:?}", full[top]);
}

#[test]
fn hand_written_gz_target_moves_the_known_vertex() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("targets/test/one.target.gz");
    write_gz(&path, "# hand-written\n5 1.0 -2.0 0.5\n7 0 0 3\n");
    let t = Target::load_gz(&path).unwrap();
    let mut p = vec![Vec3::ONE; 8];
    t.apply(&mut p, 0.4);
    assert!(
        (p[5] - Vec3::new(1.04, 0.92, 1.02)).length() < 1e-6,
        "{:?}",
        p[5]
    );
    assert!(
        (p[7] - Vec3::new(1.0, 1.0, 1.12)).length() < 1e-6,
        "{:?}",
        p[7]
    );
    assert_eq!(p[6], Vec3::ONE);
    // Through the cache by its relative name.
    let cache = TargetCache::new(Assets::at(dir.path()), 8);
    assert_eq!(cache.get("test/one").unwrap().len(), 2);
    assert_eq!(cache.len(), 1);
}

#[test]
fn malformed_target_line_names_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.target.gz");
    write_gz(&path, "0 1 2 3\n1 2 3 4\n2 1.0 oops 3\n");
    let e = Target::load_gz(&path).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("bad.target.gz:3:") && msg.contains("dy `oops`"),
        "{msg}"
    );
    assert!(matches!(e, BodyError::TargetParse { line: 3, .. }));
}

#[test]
fn out_of_range_target_index_is_an_error_at_load() {
    let dir = tempfile::tempdir().unwrap();
    write_gz(
        &dir.path().join("targets/x/far.target.gz"),
        "0 0 0 1\n19158 0 0 1\n",
    );
    let cache = TargetCache::new(Assets::at(dir.path()), 19158);
    let msg = cache.get("x/far").unwrap_err().to_string();
    assert!(
        msg.contains("far.target.gz:2") && msg.contains("19158"),
        "{msg}"
    );
    assert!(cache.is_empty());
    let msg = cache.get("x/none").unwrap_err().to_string();
    assert!(msg.contains("none.target.gz"), "{msg}");
}

#[test]
fn real_target_applies_its_exact_offsets() {
    let a = assets();
    let t = Target::load_gz(&a.target("macrodetails/caucasian-female-young")).unwrap();
    assert!(t.len() > 19000, "{} entries", t.len());
    t.validate(19158).unwrap();
    let base = shaper().template().full_positions();
    let mut p = base.to_vec();
    t.apply(&mut p, 0.7);
    for k in [0, 1, t.len() / 2, t.len() - 1] {
        let i = t.indices()[k] as usize;
        let want = base[i] + t.offsets_dm()[k] * 0.07;
        assert!((p[i] - want).length() < 1e-6, "vertex {i}");
    }
}

#[test]
fn macro_json_agrees_with_the_rule() {
    let path = assets().macro_json();
    check_macro_json(&std::fs::read_to_string(&path).unwrap(), "macro.json").unwrap();
}

#[test]
fn macro_weights_at_all_corners() {
    let a = assets();
    for gender in [0.0, 1.0] {
        for (age, age_label) in [
            (0.0, "baby"),
            (0.1875, "child"),
            (0.5, "young"),
            (1.0, "old"),
        ] {
            for (muscle, ml) in [(0.0, "min"), (0.5, "average"), (1.0, "max")] {
                for (weight, wl) in [(0.0, "min"), (0.5, "average"), (1.0, "max")] {
                    for height in [0.0, 0.5, 1.0] {
                        for proportions in [0.0, 0.5, 1.0] {
                            let p = MacroParams {
                                gender,
                                age,
                                muscle,
                                weight,
                                height,
                                proportions,
                                ..Default::default()
                            };
                            let w = weights(&p);
                            let g = if gender == 0.0 { "female" } else { "male" };
                            let stem = format!("{g}-{age_label}-{ml}muscle-{wl}weight");
                            assert_eq!(w[&format!("macrodetails/universal-{stem}")], 1.0, "{p:?}");
                            for race in ["african", "asian", "caucasian"] {
                                let rw = w[&format!("macrodetails/{race}-{g}-{age_label}")];
                                assert!((rw - 1.0 / 3.0).abs() < 1e-7);
                            }
                            let hl = [(0.0, "minheight"), (1.0, "maxheight")];
                            let height_target = hl
                                .iter()
                                .find(|(v, _)| *v == height)
                                .map(|(_, l)| format!("macrodetails/height/{stem}-{l}"));
                            let pl = [(0.0, "uncommonproportions"), (1.0, "idealproportions")];
                            let prop_target = pl
                                .iter()
                                .find(|(v, _)| *v == proportions && age_label != "baby")
                                .map(|(_, l)| format!("macrodetails/proportions/{stem}-{l}"));
                            let mut expected: HashSet<String> = ["african", "asian", "caucasian"]
                                .iter()
                                .map(|r| format!("macrodetails/{r}-{g}-{age_label}"))
                                .collect();
                            expected.insert(format!("macrodetails/universal-{stem}"));
                            expected.extend(height_target.clone());
                            expected.extend(prop_target.clone());
                            let got: HashSet<String> = w.keys().cloned().collect();
                            assert_eq!(got, expected, "{p:?}");
                            for t in height_target.iter().chain(&prop_target) {
                                assert_eq!(w[t], 1.0);
                            }
                            for name in w.keys() {
                                assert!(a.target(name).is_file(), "no file for {name}");
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn macro_weights_at_mid_values() {
    let p = MacroParams {
        gender: 0.25,
        age: 0.75,
        muscle: 0.25,
        weight: 0.75,
        height: 0.75,
        proportions: 0.25,
        african: 0.5,
        asian: 0.25,
        caucasian: 0.25,
    };
    let w = weights(&p);
    // female 0.75, male 0.25; young 0.5, old 0.5; min 0.5, average 0.5
    // muscle; average 0.5, max 0.5 weight; max height 0.5; uncommon 0.5.
    // race 3×2×2, universal 2×2×2×2, height and proportions 16 × 1 each.
    assert_eq!(w.len(), 12 + 16 + 16 + 16, "{}", w.len());
    assert_eq!(
        w["macrodetails/universal-female-young-minmuscle-averageweight"],
        0.75 * 0.5 * 0.5 * 0.5
    );
    assert_eq!(
        w["macrodetails/height/male-old-averagemuscle-maxweight-maxheight"],
        0.25 * 0.5 * 0.5 * 0.5 * 0.5
    );
    assert_eq!(
        w["macrodetails/proportions/female-old-minmuscle-maxweight-uncommonproportions"],
        0.75 * 0.5 * 0.5 * 0.5 * 0.5
    );
    assert_eq!(w["macrodetails/african-female-young"], 0.5 * 0.75 * 0.5);
    assert_eq!(w["macrodetails/asian-male-old"], 0.25 * 0.25 * 0.5);
    assert!((family_sum(&w, MacroFamily::Universal) - 1.0).abs() < 1e-6);
    assert!((family_sum(&w, MacroFamily::Race) - 1.0).abs() < 1e-6);
    // The neutral height and proportions carry the other half.
    assert!((family_sum(&w, MacroFamily::Height) - 0.5).abs() < 1e-6);
    assert!((family_sum(&w, MacroFamily::Proportions) - 0.5).abs() < 1e-6);

    // Between baby and child: baby 1 − 0.1/0.1875, child the rest; babies
    // have no proportions files, so that family loses the baby share.
    let p = MacroParams {
        age: 0.1,
        proportions: 1.0,
        ..Default::default()
    };
    let w = weights(&p);
    let baby = 1.0 - 0.1 / 0.1875;
    let got = w["macrodetails/universal-male-baby-averagemuscle-averageweight"] as f64;
    assert!((got - 0.5 * baby).abs() < 1e-6, "{got}");
    assert!((family_sum(&w, MacroFamily::Proportions) - (1.0 - baby)).abs() < 1e-6);
    assert!((family_sum(&w, MacroFamily::Universal) - 1.0).abs() < 1e-6);
}

#[test]
fn default_body_is_base_plus_default_macro_targets() {
    let a = assets();
    let s = shaper();
    let got = s.shape(&ShapeParams::default()).unwrap();
    let mut want = s.template().full_positions().to_vec();
    let list = MacroParams::default().target_weights().unwrap();
    assert_eq!(list.len(), 8);
    for (rel, w) in &list {
        Target::load_gz(&a.target(rel))
            .unwrap()
            .apply(&mut want, *w);
    }
    let max_diff = got
        .iter()
        .zip(&want)
        .map(|(g, w)| (*g - *w).length())
        .fold(0.0f32, f32::max);
    assert_eq!(max_diff, 0.0);
    // The default body differs from the raw base mesh (race targets move it).
    let moved = got
        .iter()
        .zip(s.template().full_positions())
        .map(|(g, b)| (*g - *b).length())
        .fold(0.0f32, f32::max);
    assert!(moved > 0.001, "moved {moved} m");
}

#[test]
fn stature_goes_the_right_way() {
    let female = stature(&adult(0.0, 0.5));
    let male = stature(&adult(1.0, 0.5));
    assert!(male > female + 0.05, "male {male} m, female {female} m");
    let short_f = stature(&adult(0.0, 0.0));
    let tall_m = stature(&adult(1.0, 1.0));
    assert!(short_f < female - 0.05 && tall_m > male + 0.05);
    eprintln!(
        "stature (m): female short {short_f:.3} / default {female:.3}; male default {male:.3} / tall {tall_m:.3}"
    );
    // The height targets are extreme: about 1.22 m to 2.45 m (docs/body.md).
    assert!(short_f > 1.1 && tall_m < 2.6, "{short_f} {tall_m}");
}

#[test]
fn grounding_puts_the_soles_at_zero() {
    let s = shaper();
    let p = s.shape_grounded(&adult(1.0, 1.0)).unwrap();
    let (lo, hi) = s.template().body_y_range(&p).unwrap();
    assert_eq!(lo, 0.0);
    assert!((hi - stature(&adult(1.0, 1.0))).abs() < 1e-5);
}

#[test]
fn detail_modifiers_apply_the_signed_side() {
    let a = assets();
    let s = shaper();
    let names = s.detail_names();
    assert_eq!(names.len(), 95, "{names:?}");
    for n in [
        "torso/torso-scale-vert-decr|incr",
        "hip/hip-trans-in|out",
        "stomach/stomach-pregnant-decr|incr",
        "legs/l-upperleg-fat-decr|incr",
        "arms/r-lowerarm-muscle-decr|incr",
        "neck/neck-trans-backward|forward",
        "buttocks/buttocks-volume-decr|incr",
        "pelvis/pelvis-tone-decr|incr",
    ] {
        assert!(names.iter().any(|x| x == n), "missing {n}");
    }
    let base = s.shape(&ShapeParams::default()).unwrap();
    for (value, file) in [
        (0.6, "torso/torso-scale-vert-incr"),
        (-0.3, "torso/torso-scale-vert-decr"),
    ] {
        let got = s
            .shape(&ShapeParams {
                details: vec![("torso/torso-scale-vert-decr|incr".into(), value)],
                ..Default::default()
            })
            .unwrap();
        let mut want = base.clone();
        Target::load_gz(&a.target(file))
            .unwrap()
            .apply(&mut want, value.abs());
        let d = got
            .iter()
            .zip(&want)
            .map(|(g, w)| (*g - *w).length())
            .fold(0.0f32, f32::max);
        assert!(d < 1e-6, "{file}: {d}");
    }
    let bad = |name: &str, v: f32| {
        s.shape(&ShapeParams {
            details: vec![(name.into(), v)],
            ..Default::default()
        })
        .unwrap_err()
        .to_string()
    };
    assert!(bad("torso/nope", 0.5).contains("unknown detail modifier `torso/nope`"));
    assert!(bad("hip/hip-trans-in|out", 1.5).contains("`hip/hip-trans-in|out` = 1.5"));
}

#[test]
fn shaping_is_deterministic_and_body_mesh_is_valid() {
    let s = shaper();
    let p = ShapeParams {
        macros: MacroParams {
            gender: 0.3,
            age: 0.6,
            muscle: 0.7,
            weight: 0.2,
            height: 0.8,
            proportions: 0.9,
            african: 0.2,
            asian: 0.5,
            caucasian: 0.3,
        },
        details: vec![
            ("stomach/stomach-pregnant-decr|incr".into(), 0.4),
            ("legs/l-leg-valgus-decr|incr".into(), -0.2),
        ],
    };
    let a = s.shape(&p).unwrap();
    let b = s.shape(&p).unwrap();
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_array() == y.to_array()));
    let mesh = s.body(&p).unwrap();
    mesh.validate().unwrap();
    assert_eq!(mesh.vertex_count(), 13380);
    assert_eq!(mesh.positions[100], a[100]);
}
