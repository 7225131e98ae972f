//! Rig calibration: shipped files, validation rules, bad input, Open3D import,
//! booth coverage, round trips and malformed-input robustness.

mod common;
use common::SplitMix;
use common::realdata;
use glam::DVec3;
use scanbooth::calib::booth::{SHIPPED_RIGS, booth6};
use scanbooth::calib::builtin::{BUILTIN_RIGS, resolve_rig};
use scanbooth::calib::open3d::{parse_pinhole_intrinsic, read_pinhole_intrinsic};
use scanbooth::calib::{
    CalibError, CalibProblem, Camera, Distortion, ExtrinsicError, ProblemKind, Rig,
};
use scanbooth::error::{Classify, ErrorClass};
use std::path::{Path, PathBuf};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn problems_of(rig: &Rig) -> Vec<(ProblemKind, Option<u16>, String)> {
    rig.validate()
        .into_iter()
        .map(|p| (p.kind, p.camera, p.field))
        .collect()
}

// ---------------------------------------------------------------- shipped rigs

#[test]
fn every_builtin_rig_has_its_file_in_calib() {
    for b in &BUILTIN_RIGS {
        let path = repo("calib").join(b.file_name());
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
            panic!(
                "{}: {e}: run `cargo run --example make_rigs -- calib/`",
                path.display()
            )
        });
        assert_eq!(
            text,
            b.rig().to_json_pretty().unwrap(),
            "{}: bytes differ from the generator",
            b.name
        );
        // By name and by path: the same rig.
        assert_eq!(resolve_rig(Path::new(b.name)).unwrap(), b.rig());
        assert_eq!(resolve_rig(&path).unwrap(), b.rig());
    }
}

#[test]
fn every_ring6_camera_covers_a_person_of_2_1_m_floor_to_crown() {
    // A body on the booth axis: radius 0.22 m, 2.1 m tall (the accuracy
    // benchmark's tallest), plus the toes 0.25 m in front of the axis.
    let mut person = cylinder_points(0.22, 2.1);
    person.push(DVec3::new(0.0, 0.0, 0.25));
    for b in BUILTIN_RIGS.iter().filter(|b| b.name.starts_with("ring6")) {
        let rig = b.rig();
        for cam in &rig.cameras {
            let t = cam.camera_to_world().unwrap().inverse();
            // The near side of the body (what the camera sees) at every height.
            let c = cam.camera_to_world().unwrap().translation;
            let towards = DVec3::new(c.x, 0.0, c.z).normalize();
            for &p in &person {
                if (p - DVec3::new(0.0, p.y, 0.0)).dot(towards) < 0.1 {
                    continue;
                }
                assert!(sees(cam, &t, p), "{}: camera {} misses {p}", b.name, cam.id);
            }
        }
    }
}

#[test]
fn shipped_rig_files_equal_generator() {
    for (name, w, h) in SHIPPED_RIGS {
        let path = repo("calib").join(name);
        let loaded = Rig::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let generated = booth6(w, h);
        assert_eq!(
            loaded, generated,
            "{name} drifted: run `cargo run --example make_rigs -- calib/`"
        );
        let bytes = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            bytes,
            generated.to_json_pretty().unwrap(),
            "{name}: bytes differ from the generator"
        );
        assert_eq!(loaded.cameras.len(), 6);
        assert!(loaded.cameras.iter().all(|c| (c.width, c.height) == (w, h)));
    }
}

#[test]
fn booth6_layout_matches_design() {
    let rig = booth6(640, 480);
    assert_eq!(rig.camera_ids(), vec![0, 1, 2, 3, 4, 5]);
    for cam in &rig.cameras {
        let t = cam.camera_to_world().unwrap();
        let c = t.translation;
        let tower = usize::from(cam.id / 2);
        let azimuth = (120.0 * tower as f64).to_radians();
        // 1.5 m from the axis at the tower's azimuth; 0.6 m / 1.5 m high.
        assert!(
            (DVec3::new(c.x, 0.0, c.z).length() - 1.5).abs() < 1e-9,
            "camera {}",
            cam.id
        );
        assert!(
            (c.x - 1.5 * azimuth.sin()).abs() < 1e-9 && (c.z - 1.5 * azimuth.cos()).abs() < 1e-9
        );
        let expected_h = if cam.id % 2 == 0 { 0.6 } else { 1.5 };
        assert!((c.y - expected_h).abs() < 1e-12);
        // Optical axis points towards the booth axis, pitched down.
        let forward = t.rotation.z_axis;
        let towards_axis = DVec3::new(-c.x, 0.0, -c.z).normalize();
        assert!(
            forward.dot(towards_axis) > 0.97,
            "camera {} forward {forward}",
            cam.id
        );
        assert!(forward.y < 0.0);
        // Portrait: camera +x points down.
        assert!(t.rotation.x_axis.y < -0.97);
        assert_eq!(cam.device, "");
        let tag = if cam.id % 2 == 0 { "LOW" } else { "HIGH" };
        assert_eq!(cam.serial, format!("SIM-T{tower}-{tag}"));
    }
}

/// Whether a world point projects inside the image (pixel centres at integer
/// coordinates, pixel `i` spans [i − ½, i + ½)) and within the depth range.
fn sees(cam: &Camera, world_to_camera: &scanbooth::geom::RigidTransform, p_world: DVec3) -> bool {
    let p = world_to_camera.apply_point_f64(p_world);
    if !(p.z >= cam.depth_min && p.z <= cam.depth_max) {
        return false;
    }
    let u = cam.fx * p.x / p.z + cam.cx;
    let v = cam.fy * p.y / p.z + cam.cy;
    u >= -0.5 && u < f64::from(cam.width) - 0.5 && v >= -0.5 && v < f64::from(cam.height) - 0.5
}

/// Points of a solid cylinder on the booth axis: radii 0..r, heights 0..h.
fn cylinder_points(radius: f64, height: f64) -> Vec<DVec3> {
    let mut pts = Vec::new();
    for hi in 0..=80 {
        let y = height * f64::from(hi) / 80.0;
        pts.push(DVec3::new(0.0, y, 0.0));
        for ri in 1..=4 {
            let r = radius * f64::from(ri) / 4.0;
            for ai in 0..72 {
                let a = f64::from(ai) * 5f64.to_radians();
                pts.push(DVec3::new(r * a.sin(), y, r * a.cos()));
            }
        }
    }
    pts
}

#[test]
fn every_tower_covers_a_two_metre_person_feet_to_head() {
    let person = cylinder_points(0.25, 2.0);
    for (_, w, h) in SHIPPED_RIGS {
        let rig = booth6(w, h);
        let views: Vec<_> = rig
            .cameras
            .iter()
            .map(|c| (c, c.camera_to_world().unwrap().inverse()))
            .collect();
        for tower in 0..3 {
            let pair = &views[2 * tower..2 * tower + 2];
            for &p in &person {
                assert!(
                    pair.iter().any(|(c, t)| sees(c, t, p)),
                    "{w}x{h}: neither camera of tower {tower} sees {p}"
                );
            }
            // Both cameras are needed: the low one misses the head, the high
            // one misses the feet on the tower-facing side.
            let (low, high) = (&pair[0], &pair[1]);
            let facing = DVec3::new(
                0.25 * (120f64 * tower as f64).to_radians().sin(),
                0.0,
                0.25 * (120f64 * tower as f64).to_radians().cos(),
            );
            assert!(
                !sees(low.0, &low.1, facing + DVec3::Y * 2.0),
                "tower {tower}: low camera sees the head"
            );
            assert!(
                !sees(high.0, &high.1, facing),
                "tower {tower}: high camera sees the feet"
            );
        }
    }
}

// ------------------------------------------------------------ bad-input files

#[test]
fn reflection_fixture_det_minus_one_is_refused() {
    let path = repo("fixtures/calib/reflection.json");
    let err = Rig::load(&path).unwrap_err();
    let CalibError::Invalid {
        ref source_name,
        ref problems,
    } = err
    else {
        panic!("expected Invalid, got {err:?}");
    };
    assert!(source_name.ends_with("fixtures/calib/reflection.json"));
    assert_eq!(problems.len(), 1, "{err}");
    assert_eq!(problems[0].kind, ProblemKind::NotRigid);
    assert_eq!(problems[0].camera, Some(1));
    assert_eq!(problems[0].field, "cameras[1].camera_to_world");
    assert!(problems[0].message.contains("determinant is -1"), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("reflection.json") && text.contains("camera 1: cameras[1].camera_to_world"),
        "{text}"
    );
    assert_eq!(err.class(), ErrorClass::BadInput);
}

#[test]
fn det_minus_one_in_booth6_names_the_camera() {
    let mut rig = booth6(640, 480);
    for row in rig.cameras[3].camera_to_world.iter_mut().take(3) {
        row[1] = -row[1]; // negate camera y: a reflection
    }
    assert_eq!(
        problems_of(&rig),
        vec![(
            ProblemKind::NotRigid,
            Some(3),
            "cameras[3].camera_to_world".into()
        )]
    );
    let err = rig.cameras[3].camera_to_world().unwrap_err();
    assert!(matches!(err, CalibError::NotRigid { camera: 3, .. }));
    assert!(
        err.to_string().starts_with("camera 3: camera_to_world: "),
        "{err}"
    );
}

#[test]
fn typo_fxx_fixture_names_field_and_expected_fields() {
    let path = repo("fixtures/calib/typo-fxx.json");
    let err = Rig::load(&path).unwrap_err();
    let CalibError::Parse {
        ref source_name,
        line,
        ref path,
        ref message,
        ..
    } = err
    else {
        panic!("expected Parse, got {err:?}");
    };
    assert!(source_name.ends_with("typo-fxx.json"));
    assert_eq!(path, "cameras[1].fxx");
    assert!(
        message.starts_with("unknown field `fxx`, expected one of"),
        "{message}"
    );
    assert!(message.contains("`fx`"), "{message}");
    let text = std::fs::read_to_string(repo("fixtures/calib/typo-fxx.json")).unwrap();
    let typo_line = text.lines().position(|l| l.contains("\"fxx\"")).unwrap() + 1;
    assert_eq!(line, typo_line);
    let shown = err.to_string();
    assert!(
        shown.contains(&format!("typo-fxx.json:{typo_line}:")) && shown.contains("cameras[1].fxx"),
        "{shown}"
    );
    assert_eq!(err.class(), ErrorClass::BadInput);
}

#[test]
fn typo_depth_scal_and_nested_typo_are_refused() {
    let good = booth6(640, 480).to_json_pretty().unwrap();
    let bad = good.replacen("\"depth_scale\"", "\"depth_scal\"", 1);
    let err = Rig::from_json_str(&bad, "booth6-typo.json").unwrap_err();
    assert!(
        matches!(err, CalibError::Parse { ref path, .. } if path == "cameras[0].depth_scal"),
        "{err}"
    );
    let shown = err.to_string();
    assert!(
        shown.starts_with("booth6-typo.json:") && shown.contains("unknown field `depth_scal`"),
        "{shown}"
    );
    assert!(shown.contains("`depth_scale`"), "{shown}");

    let bad = good.replacen("\"lateral_jitter_px\"", "\"lateral_jiter_px\"", 1);
    let err = Rig::from_json_str(&bad, "s.json").unwrap_err();
    assert!(
        matches!(err, CalibError::Parse { ref path, .. } if path == "cameras[0].sensor.lateral_jiter_px"),
        "{err}"
    );

    let bad = good.replacen("\"floor\"", "\"flor\"", 1);
    let err = Rig::from_json_str(&bad, "f.json").unwrap_err();
    assert!(
        matches!(err, CalibError::Parse { ref path, .. } if path == "flor"),
        "{err}"
    );
}

#[test]
fn missing_camera_is_reported_with_file_and_ids() {
    // two-cameras.json defines cameras 0 and 2; a session refers to 0, 1, 2, 3.
    let path = repo("fixtures/calib/two-cameras.json");
    let rig = Rig::load(&path).unwrap();
    rig.require_cameras("two-cameras.json", &[2, 0]).unwrap();
    let err = rig
        .require_cameras(&path.display().to_string(), &[0, 1, 2, 3, 1])
        .unwrap_err();
    let CalibError::MissingCameras {
        ref missing,
        ref available,
        ref rig,
        ..
    } = err
    else {
        panic!("expected MissingCameras, got {err:?}");
    };
    assert_eq!(missing, &[1, 3]);
    assert_eq!(available, &[0, 2]);
    assert_eq!(rig, "two-cameras");
    let shown = err.to_string();
    assert!(
        shown.contains("two-cameras.json")
            && shown.contains("no camera 1, 3")
            && shown.contains("`cameras`"),
        "{shown}"
    );
    assert_eq!(err.class(), ErrorClass::BadInput);

    // booth6 without camera 3.
    let mut rig = booth6(640, 480);
    rig.cameras.remove(3);
    assert!(rig.validate().is_empty());
    let err = rig
        .require_cameras("booth6.json", &[0, 1, 2, 3, 4, 5])
        .unwrap_err();
    assert!(matches!(err, CalibError::MissingCameras { ref missing, .. } if missing == &[3]));
}

#[test]
fn several_problems_in_one_file_are_all_reported() {
    let err = Rig::load(&repo("fixtures/calib/many-problems.json")).unwrap_err();
    let got: Vec<_> = err
        .problems()
        .iter()
        .map(|p| (p.kind, p.camera, p.field.as_str()))
        .collect();
    assert_eq!(
        got,
        vec![
            (ProblemKind::Version, None, "version"),
            (ProblemKind::Volume, None, "volume.min[1]"),
            (ProblemKind::FocalLength, Some(0), "cameras[0].fx"),
            (ProblemKind::PrincipalPoint, Some(0), "cameras[0].cx"),
            (ProblemKind::DuplicateId, Some(0), "cameras[1].id"),
            (ProblemKind::DepthRange, Some(0), "cameras[1].depth_min"),
        ]
    );
    let shown = err.to_string();
    let lines: Vec<_> = shown.lines().collect();
    assert_eq!(lines.len(), 7, "{shown}");
    assert!(
        lines[0].contains("many-problems.json") && lines[0].contains("6 problem(s)"),
        "{shown}"
    );
    assert_eq!(
        lines[3],
        "  - camera 0: cameras[0].fx: focal length must be > 0 px and finite, got -525"
    );
    assert!(
        lines[1].contains("unsupported rig format version 3, expected 1 or 2"),
        "{shown}"
    );
}

#[test]
fn missing_file_is_an_io_error_naming_the_path() {
    let err = Rig::load(Path::new("/nonexistent/rig.json")).unwrap_err();
    assert!(
        matches!(err, CalibError::Io { ref source, .. } if source.kind() == std::io::ErrorKind::NotFound)
    );
    assert!(err.to_string().contains("/nonexistent/rig.json"), "{err}");
    assert_eq!(err.class(), ErrorClass::BadInput);
}

#[test]
fn missing_required_field_is_named() {
    let good = booth6(320, 240).to_json_pretty().unwrap();
    let bad = good.replacen("      \"cy\": 119.5,\n", "", 1);
    assert_ne!(bad, good);
    let err = Rig::from_json_str(&bad, "m.json").unwrap_err();
    assert!(
        matches!(err, CalibError::Parse { ref path, ref message, .. }
        if path == "cameras[0]" && message == "missing field `cy`"),
        "{err}"
    );
}

// ------------------------------------------------------ one rule, one problem

type Mutation = (
    &'static str,
    fn(&mut Rig),
    (ProblemKind, Option<u16>, &'static str),
);

#[test]
fn each_rule_reports_exactly_its_problem() {
    use ProblemKind::*;
    let cases: Vec<Mutation> = vec![
        ("version", |r| r.version = 3, (Version, None, "version")),
        (
            "no cameras",
            |r| r.cameras.clear(),
            (NoCameras, None, "cameras"),
        ),
        (
            "duplicate id",
            |r| r.cameras[2].id = 0,
            (DuplicateId, Some(0), "cameras[2].id"),
        ),
        (
            "width 0",
            |r| r.cameras[1].width = 0,
            (ImageSize, Some(1), "cameras[1].width"),
        ),
        (
            "height 0",
            |r| r.cameras[1].height = 0,
            (ImageSize, Some(1), "cameras[1].height"),
        ),
        (
            "fx 0",
            |r| r.cameras[1].fx = 0.0,
            (FocalLength, Some(1), "cameras[1].fx"),
        ),
        (
            "fx negative",
            |r| r.cameras[5].fx = -1.0,
            (FocalLength, Some(5), "cameras[5].fx"),
        ),
        (
            "fy NaN",
            |r| r.cameras[0].fy = f64::NAN,
            (FocalLength, Some(0), "cameras[0].fy"),
        ),
        (
            "fy inf",
            |r| r.cameras[0].fy = f64::INFINITY,
            (FocalLength, Some(0), "cameras[0].fy"),
        ),
        (
            "cx < 0",
            |r| r.cameras[2].cx = -0.1,
            (PrincipalPoint, Some(2), "cameras[2].cx"),
        ),
        (
            "cx = width",
            |r| r.cameras[2].cx = 640.0,
            (PrincipalPoint, Some(2), "cameras[2].cx"),
        ),
        (
            "cy = height",
            |r| r.cameras[2].cy = 480.0,
            (PrincipalPoint, Some(2), "cameras[2].cy"),
        ),
        (
            "distortion NaN",
            |r| {
                r.cameras[4].distortion = Some(scanbooth::calib::Distortion {
                    k2: f64::NAN,
                    ..Default::default()
                });
            },
            (Distortion, Some(4), "cameras[4].distortion.k2"),
        ),
        (
            "depth_scale 0",
            |r| r.cameras[3].depth_scale = 0.0,
            (DepthScale, Some(3), "cameras[3].depth_scale"),
        ),
        (
            "depth_min 0",
            |r| r.cameras[3].depth_min = 0.0,
            (DepthRange, Some(3), "cameras[3].depth_min"),
        ),
        (
            "depth_min >= depth_max",
            |r| r.cameras[3].depth_min = 4.0,
            (DepthRange, Some(3), "cameras[3].depth_min"),
        ),
        (
            "depth_max inf",
            |r| r.cameras[3].depth_max = f64::INFINITY,
            (DepthRange, Some(3), "cameras[3].depth_max"),
        ),
        (
            "not orthonormal",
            |r| r.cameras[1].camera_to_world[0][0] += 1e-4,
            (NotRigid, Some(1), "cameras[1].camera_to_world"),
        ),
        (
            "last row",
            |r| r.cameras[1].camera_to_world[3][2] = 0.5,
            (NotRigid, Some(1), "cameras[1].camera_to_world"),
        ),
        (
            "translation NaN",
            |r| r.cameras[1].camera_to_world[1][3] = f64::NAN,
            (NotRigid, Some(1), "cameras[1].camera_to_world"),
        ),
        (
            "faces away",
            |r| {
                for row in r.cameras[2].camera_to_world.iter_mut().take(3) {
                    row[0] = -row[0];
                    row[2] = -row[2];
                }
            },
            (FacesAwayFromVolume, Some(2), "cameras[2].camera_to_world"),
        ),
        (
            "axial a negative",
            |r| r.cameras[0].sensor.axial_noise.a = -0.001,
            (SensorModel, Some(0), "cameras[0].sensor.axial_noise.a"),
        ),
        (
            "jitter NaN",
            |r| r.cameras[0].sensor.lateral_jitter_px = f64::NAN,
            (SensorModel, Some(0), "cameras[0].sensor.lateral_jitter_px"),
        ),
        (
            "grazing 91",
            |r| r.cameras[0].sensor.grazing_dropout_deg = 91.0,
            (
                SensorModel,
                Some(0),
                "cameras[0].sensor.grazing_dropout_deg",
            ),
        ),
        (
            "flying 1.5",
            |r| r.cameras[0].sensor.flying_pixel_prob = 1.5,
            (SensorModel, Some(0), "cameras[0].sensor.flying_pixel_prob"),
        ),
        (
            "missing -0.1",
            |r| r.cameras[0].sensor.missing_fraction = -0.1,
            (SensorModel, Some(0), "cameras[0].sensor.missing_fraction"),
        ),
        (
            "baseline 0",
            |r| {
                if let Some(d) = r.cameras[0].sensor.disparity.as_mut() {
                    d.baseline = 0.0;
                }
            },
            (SensorModel, Some(0), "cameras[0].sensor.disparity.baseline"),
        ),
        (
            "extrinsic error negative",
            |r| {
                r.cameras[0].sensor.extrinsic_error = Some(ExtrinsicError {
                    rotation_deg: -1.0,
                    translation: 0.0,
                });
            },
            (
                SensorModel,
                Some(0),
                "cameras[0].sensor.extrinsic_error.rotation_deg",
            ),
        ),
        (
            "volume empty x",
            |r| r.volume.min[0] = 0.9,
            (Volume, None, "volume.min[0]"),
        ),
        (
            "volume max NaN",
            |r| r.volume.max[2] = f64::NAN,
            (Volume, None, "volume.max[2]"),
        ),
        (
            "floor tolerance 0",
            |r| r.floor.tolerance = 0.0,
            (Floor, None, "floor.tolerance"),
        ),
        (
            "floor height inf",
            |r| r.floor.height = f64::INFINITY,
            (Floor, None, "floor.height"),
        ),
        (
            "front tilted",
            |r| r.front = Some([0.0, 0.3, 0.954]),
            (Front, None, "front"),
        ),
        (
            "front not unit",
            |r| r.front = Some([0.0, 0.0, 2.0]),
            (Front, None, "front"),
        ),
        (
            "front NaN",
            |r| r.front = Some([f64::NAN, 0.0, 1.0]),
            (Front, None, "front"),
        ),
    ];
    for (what, mutate, (kind, camera, field)) in cases {
        let mut rig = booth6(640, 480);
        mutate(&mut rig);
        let problems: Vec<CalibProblem> = rig.validate();
        assert_eq!(problems.len(), 1, "{what}: {problems:#?}");
        let p = &problems[0];
        assert_eq!(
            (p.kind, p.camera, p.field.as_str()),
            (kind, camera, field),
            "{what}: {p}"
        );
        assert!(!p.message.is_empty());
        // The file-level error shows the field.
        let err = CalibError::Invalid {
            source_name: "r.json".into(),
            problems,
        };
        assert!(err.to_string().contains(field), "{what}: {err}");
    }
}

#[test]
fn the_booth_front_defaults_to_plus_z_and_round_trips() {
    let mut rig = booth6(640, 480);
    assert_eq!(rig.front_yaw_deg(), 0.0);
    // A booth whose front is +X: the customer faces 90° about +Y.
    rig.front = Some([1.0, 0.0, 0.0]);
    assert_eq!(rig.validate(), vec![]);
    assert!((rig.front_yaw_deg() - 90.0).abs() < 1e-12);
    let text = serde_json::to_string(&rig).unwrap();
    assert!(text.contains("\"front\":[1.0,0.0,0.0]"), "{text}");
    let back: scanbooth::calib::Rig = serde_json::from_str(&text).unwrap();
    assert_eq!(back, rig);
    // Without the field the file is what it was: no `front` key.
    let plain = serde_json::to_string(&booth6(640, 480)).unwrap();
    assert!(!plain.contains("front"), "{plain}");
}

#[test]
fn camera_inside_volume_looking_at_centre_is_valid() {
    let mut rig = booth6(640, 480);
    // Camera 0 looks along −Z (pitched): move it inside the volume, in front
    // of the centre, at z = 0.5 m.
    rig.cameras[0].camera_to_world[2][3] = 0.5;
    assert_eq!(rig.validate(), vec![]);
}

// ------------------------------------------------------------- Open3D import

#[test]
fn open3d_primesense_intrinsics() {
    let k = read_pinhole_intrinsic(&realdata("primesense-intrinsics.json")).unwrap();
    assert_eq!((k.width, k.height), (640, 480));
    assert_eq!((k.fx, k.fy, k.cx, k.cy), (525.0, 525.0, 319.5, 239.5));
    // Booth cameras use exactly these intrinsics: importing changes nothing.
    let base = booth6(640, 480).cameras[2].clone();
    assert_eq!(k.camera(&base), base);
    // Into a low-res camera: size and intrinsics replaced, the rest kept.
    let mut low = booth6(160, 120).cameras[1].clone();
    low.distortion = Some(Distortion {
        k1: 0.1,
        ..Default::default()
    });
    let cam = k.camera(&low);
    assert_eq!(
        (cam.width, cam.height, cam.fx, cam.cx),
        (640, 480, 525.0, 319.5)
    );
    assert_eq!(cam.distortion, None);
    assert_eq!(
        (cam.id, &cam.serial, cam.camera_to_world),
        (1, &low.serial, low.camera_to_world)
    );
    let k_mat = cam.intrinsics_matrix();
    let px = k_mat * DVec3::new(0.2, -0.1, 2.0);
    assert_eq!(
        (px.x / px.z, px.y / px.z),
        (525.0 * 0.1 + 319.5, 525.0 * -0.05 + 239.5)
    );
}

#[test]
fn open3d_slambook_intrinsics_are_another_format_and_refused() {
    // slambook-5view/intrinsics.json stores fx, fy, cx, cy, depth_scale as
    // plain fields, not Open3D's intrinsic_matrix: the importer names that.
    let path = realdata("slambook-5view/intrinsics.json");
    let err = read_pinhole_intrinsic(&path).unwrap_err();
    let CalibError::Parse {
        ref path,
        ref message,
        ..
    } = err
    else {
        panic!("expected Parse, got {err:?}");
    };
    assert_eq!(path, "fx");
    assert!(
        message.starts_with("unknown field `fx`") && message.contains("`intrinsic_matrix`"),
        "{message}"
    );
    assert!(
        err.to_string().contains("slambook-5view/intrinsics.json"),
        "{err}"
    );
}

#[test]
fn open3d_bad_matrices_are_invalid() {
    let err = parse_pinhole_intrinsic(
        r#"{"width": 640, "height": 480, "intrinsic_matrix": [-525, 0, 0, 0, 525, 0, 319.5, 239.5, 2]}"#,
        "k.json",
    )
    .unwrap_err();
    let got: Vec<_> = err
        .problems()
        .iter()
        .map(|p| (p.kind, p.field.as_str()))
        .collect();
    assert_eq!(
        got,
        vec![
            (ProblemKind::NotPinhole, "intrinsic_matrix[8]"),
            (ProblemKind::FocalLength, "intrinsic_matrix[0]")
        ]
    );
}

// ------------------------------------------------------------ round trips

#[test]
fn rig_json_round_trip_is_exact() {
    for (_, w, h) in SHIPPED_RIGS {
        let rig = booth6(w, h);
        let text = rig.to_json_pretty().unwrap();
        assert_eq!(Rig::from_json_str(&text, "rt.json").unwrap(), rig);
    }
    // Optional fields present, awkward numbers.
    let mut rig = booth6(640, 480);
    rig.cameras[0].distortion = Some(Distortion {
        k1: 0.1234567890123,
        k2: -1e-300,
        p1: 3e-17,
        p2: 0.0,
        k3: 1.0 / 3.0,
    });
    rig.cameras[0].sensor.extrinsic_error = Some(ExtrinsicError {
        rotation_deg: 0.2,
        translation: 0.003,
    });
    rig.cameras[1].sensor.disparity = None;
    rig.cameras[1].device = "/dev/v4l/by-id/usb-PrimeSense_[1]\"x\"-video-index0".into();
    rig.cameras[1].fx = 525.000000000001;
    let text = rig.to_json_pretty().unwrap();
    let back = Rig::from_json_str(&text, "rt.json").unwrap();
    assert_eq!(back, rig);
    assert!(!text.contains("\"disparity\": null"));
}

#[test]
fn sensor_block_may_be_omitted_and_defaults_to_ideal() {
    let text = std::fs::read_to_string(repo("fixtures/calib/two-cameras.json")).unwrap();
    assert!(!text.contains("sensor"));
    let rig = Rig::from_json_str(&text, "two-cameras.json").unwrap();
    assert_eq!(
        rig.cameras[0].sensor,
        scanbooth::calib::SensorModel::default()
    );
    assert_eq!(rig.cameras[0].sensor.disparity, None);
}

// -------------------------------------------------- malformed input, no panic

#[test]
fn random_bytes_and_mutated_rigs_never_panic() {
    let good = booth6(640, 480).to_json_pretty().unwrap();
    let mut rng = SplitMix(0x5CA7_B007);
    let (mut ok, mut parse, mut invalid) = (0, 0, 0);
    let mut check = |text: &str| match Rig::from_json_str(text, "fuzz.json") {
        Ok(rig) => {
            assert!(rig.validate().is_empty());
            ok += 1;
        }
        Err(e) => {
            assert!(e.to_string().starts_with("fuzz.json"), "{e}");
            match e {
                CalibError::Parse { .. } => parse += 1,
                CalibError::Invalid { ref problems, .. } => {
                    assert!(!problems.is_empty());
                    invalid += 1
                }
                other => panic!("unexpected error kind {other:?}"),
            }
        }
    };
    // Random byte strings, some starting like JSON.
    for i in 0..1500 {
        let len = rng.below(200);
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
        if i % 2 == 0 {
            bytes.insert(0, b'{');
        }
        check(&String::from_utf8_lossy(&bytes));
    }
    let alphabet = b"{}[]:,\"0123456789.-e +truefalsnl";
    for _ in 0..500 {
        let len = rng.below(80);
        let bytes: Vec<u8> = (0..len)
            .map(|_| alphabet[rng.below(alphabet.len())])
            .collect();
        check(&String::from_utf8_lossy(&bytes));
    }
    // Mutations of booth6.json: byte flips, truncations, digit changes.
    let src = good.as_bytes();
    for i in 0..3000 {
        let mut bytes = src.to_vec();
        match i % 3 {
            0 => {
                for _ in 0..1 + rng.below(3) {
                    let at = rng.below(bytes.len());
                    bytes[at] ^= 1 << rng.below(8);
                }
            }
            1 => bytes.truncate(rng.below(src.len())),
            _ => {
                // Replace one digit or sign: keeps the JSON well formed more often.
                let at = rng.below(bytes.len());
                if let Some(k) = bytes[at..].iter().position(|b| b.is_ascii_digit()) {
                    bytes[at + k] = b"0123456789-"[rng.below(11)];
                }
            }
        }
        check(&String::from_utf8_lossy(&bytes));
    }
    check(&good);
    assert!(
        ok >= 1 && parse > 1000 && invalid > 50,
        "ok {ok}, parse {parse}, invalid {invalid}"
    );
}

#[test]
fn deep_nesting_and_huge_numbers_are_parse_errors() {
    // The typed schema refuses a nested array before descending, so deep
    // nesting cannot exhaust the stack (serde_json also limits depth to 128).
    let deep = format!(
        "{{\"version\": {}{}",
        "[".repeat(100_000),
        "]".repeat(100_000)
    );
    let err = Rig::from_json_str(&deep, "deep.json").unwrap_err();
    assert!(
        matches!(err, CalibError::Parse { ref path, .. } if path == "version"),
        "{err}"
    );
    let deep = "[".repeat(100_000);
    let err = Rig::from_json_str(&deep, "deep.json").unwrap_err();
    assert!(
        matches!(
            err,
            CalibError::Parse {
                line: 1,
                column: 1,
                ..
            }
        ),
        "{err}"
    );
    let good = booth6(640, 480).to_json_pretty().unwrap();
    let huge = good.replacen("\"fx\": 525.0", "\"fx\": 1e400", 1);
    let err = Rig::from_json_str(&huge, "huge.json").unwrap_err();
    assert!(
        matches!(err, CalibError::Parse { ref path, .. } if path == "cameras[0].fx"),
        "{err}"
    );
    let big_id = good.replacen("\"id\": 5", "\"id\": 70000", 1);
    let err = Rig::from_json_str(&big_id, "id.json").unwrap_err();
    assert!(
        matches!(err, CalibError::Parse { ref path, .. } if path == "cameras[5].id"),
        "{err}"
    );
}

#[test]
fn a_folder_is_not_a_rig_file() {
    let err = Rig::load(&repo("fixtures/calib")).unwrap_err();
    assert!(matches!(err, CalibError::Io { .. }), "{err}");
    assert!(err.to_string().contains("fixtures/calib"), "{err}");
    assert_eq!(err.class(), ErrorClass::BadInput);
}
