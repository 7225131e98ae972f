//! Unit tests of the joint solve: exact observations under both gauges,
//! refusals by name, the consensus, the spread and the yaw-and-shift fit.

use super::*;
use crate::calib::booth::booth6;

/// booth6 with every camera turned by 1-2° and shifted 1-2 cm
/// (deterministic), and ball positions on a grid in the volume.
fn setup() -> (Rig, Rig, Vec<DVec3>) {
    let truth = booth6(640, 480);
    let mut believed = truth.clone();
    for (k, c) in believed.cameras.iter_mut().enumerate() {
        let p = c.camera_to_world().unwrap();
        let axis = DVec3::new(1.0, 0.3 * k as f64, -0.5).normalize();
        let r = DMat3::from_axis_angle(axis, (1.0 + 0.2 * k as f64).to_radians());
        let t = DVec3::new(0.01, -0.015, 0.02) * (1.0 - 0.1 * k as f64);
        c.camera_to_world = RigidTransform::new(r * p.rotation, p.translation + t).to_rows();
    }
    let mut centres = Vec::new();
    for y in [0.4, 0.9, 1.4, 1.9] {
        for (x, z) in [
            (0.0, 0.0),
            (0.35, 0.2),
            (-0.3, 0.25),
            (0.1, -0.35),
            (-0.2, -0.2),
        ] {
            centres.push(DVec3::new(x, y, z));
        }
    }
    (truth, believed, centres)
}

/// Exact detections of `centres` by every camera of `truth` (those in
/// front of it), except what `skip` says.
fn exact(truth: &Rig, centres: &[DVec3], skip: impl Fn(u16, usize) -> bool) -> Vec<Observation> {
    let mut out = Vec::new();
    for c in &truth.cameras {
        let inv = c.camera_to_world().unwrap().inverse();
        for (j, &x) in centres.iter().enumerate() {
            let p = inv.apply_point_f64(x);
            if p.z > 0.5 && !skip(c.id, j) {
                out.push(Observation {
                    camera: c.id,
                    position: j,
                    centre: p,
                    covariance: DMat3::IDENTITY * 1e-8,
                });
            }
        }
    }
    out
}

/// Exact centres and floors recover every pose from a rig off by 1-2°
/// and 1-2 cm: with camera 0 held still, relative to it; with the floor
/// gauge, height and tilt absolutely and the yaw and horizontal shift to
/// the least-squares fit of the believed centres. Centres to 1e-9 m,
/// rotations to 2e-6 rad: the angle comes from acos of the trace, and
/// booth6's matrices are rounded to 1e-12.
#[test]
fn exact_observations_recover_every_pose_under_both_gauges() {
    let (truth, believed, centres) = setup();
    let obs = exact(&truth, &centres, |_, _| false);
    let floors: BTreeMap<u16, FloorObservation> = truth
        .cameras
        .iter()
        .map(|c| {
            let pose = c.camera_to_world().unwrap();
            // The floor y = 0 in the camera frame: n = Rᵀ·Y, d = −t.y.
            let n = pose.rotation.transpose() * DVec3::Y;
            let floor = FloorObservation {
                normal: n,
                offset: -pose.translation.y,
                inliers: 1000,
                rms_m: 0.0,
                median_depth_m: 2.0,
            };
            (c.id, floor)
        })
        .collect();
    let options = SolveOptions {
        model_sigma_m: 1e-6,
        gauge: Gauge::Camera(0),
        ..SolveOptions::default()
    };
    let s = solve_rig(&believed, &obs, &floors, &options).unwrap();
    assert!(s.refusals().is_empty(), "{:?}", s.refusals());
    let t0 = truth.cameras[0].camera_to_world().unwrap();
    let align = t0.compose(&s.cameras[0].camera_to_world.inverse());
    for (c, t) in s.cameras.iter().zip(&truth.cameras) {
        let (a, d) = t
            .camera_to_world()
            .unwrap()
            .difference(&align.compose(&c.camera_to_world));
        assert!(a < 2e-6 && d < 1e-9, "camera {}: {a} rad {d} m", c.camera);
    }
    let s = solve_rig(
        &believed,
        &obs,
        &floors,
        &SolveOptions {
            gauge: Gauge::Floor,
            ..options
        },
    )
    .unwrap();
    assert_eq!(s.floors_used, 6);
    let pairs: Vec<(DVec3, DVec3)> = s
        .cameras
        .iter()
        .zip(&truth.cameras)
        .map(|(c, t)| {
            (
                c.camera_to_world.translation,
                t.camera_to_world().unwrap().translation,
            )
        })
        .collect();
    let align = yaw_and_shift(&pairs);
    for (c, t) in s.cameras.iter().zip(&truth.cameras) {
        let (a, d) = t
            .camera_to_world()
            .unwrap()
            .difference(&align.compose(&c.camera_to_world));
        assert!(a < 2e-6 && d < 1e-9, "camera {}: {a} rad {d} m", c.camera);
        let f = c.floor.unwrap();
        assert!(f.height.abs() < 1e-9 && f.tilt_deg < 1e-7, "{f:?}");
    }
    // The yaw and shift left to convention are small: the believed
    // rig's perturbations average out over six cameras.
    let (a, d) = (align.rotation_angle(), align.translation.length());
    assert!(a < 0.03 && d < 0.03, "{a} rad {d} m");
}

/// A camera that saw the ball only on a vertical line, and one that saw
/// it three times, are refused, each named with what is missing; the
/// others are still solved.
#[test]
fn unconstrained_cameras_are_refused_by_name() {
    let (truth, believed, centres) = setup();
    // Camera 5 sees only the positions on the booth axis (a vertical
    // line), camera 2 only three positions.
    let obs = exact(&truth, &centres, |cam, j| {
        (cam == 5 && j % 5 != 0) || (cam == 2 && j >= 3)
    });
    let s = solve_rig(
        &believed,
        &obs,
        &BTreeMap::new(),
        &SolveOptions {
            gauge: Gauge::Camera(0),
            ..SolveOptions::default()
        },
    )
    .unwrap();
    let refusals = s.refusals();
    assert_eq!(refusals.len(), 2, "{refusals:?}");
    assert!(
        refusals[0].starts_with(
            "camera 2: saw the ball together with another camera at 3 position(s); need at least 4"
        ),
        "{}",
        refusals[0]
    );
    assert!(
        refusals[1].starts_with("camera 5: its 4 positions lie along a line"),
        "{}",
        refusals[1]
    );
    assert!(s.cameras.iter().filter(|c| c.refusal.is_none()).count() == 4);
    // The floor gauge without any floor cannot be fixed: an error that
    // says what to do.
    let e = solve_rig(&believed, &obs, &BTreeMap::new(), &SolveOptions::default()).unwrap_err();
    assert!(e.to_string().contains("--fixed"), "{e}");
}

#[test]
fn yaw_and_shift_recovers_a_turn_and_a_shift() {
    let g = RigidTransform::new(DMat3::from_rotation_y(0.3), DVec3::new(0.2, 0.0, -0.1));
    let pts = [
        DVec3::new(1.0, 0.5, 0.0),
        DVec3::new(-0.5, 1.5, 1.0),
        DVec3::new(0.0, 0.6, -1.2),
    ];
    let pairs: Vec<_> = pts.iter().map(|&p| (p, g.apply_point_f64(p))).collect();
    let got = yaw_and_shift(&pairs);
    let (angle, dist) = got.difference(&g);
    assert!(angle < 1e-12 && dist < 1e-12, "{angle} {dist}");
}

/// Five cameras place the ball within 0.2 m of each other, a sixth
/// found the hand 0.8 m away: the five are the group.
#[test]
fn the_consensus_drops_the_far_detection() {
    let mut pts: Vec<DVec3> = (0..5)
        .map(|k| DVec3::new(0.04 * k as f64, 1.0, 0.03 * k as f64))
        .collect();
    pts.insert(2, DVec3::new(0.5, 0.3, 0.4));
    assert_eq!(
        consensus(&pts, 0.35),
        vec![true, true, false, true, true, true]
    );
    assert!(consensus(&[], 0.35).is_empty());
}

#[test]
fn points_on_a_line_have_no_second_spread() {
    let line: Vec<DVec3> = (0..5)
        .map(|i| DVec3::new(0.1 * i as f64, 0.2, 2.0))
        .collect();
    assert!(second_spread(&line) < 1e-12);
    let square = [
        DVec3::new(0.0, 0.0, 2.0),
        DVec3::new(0.2, 0.0, 2.0),
        DVec3::new(0.0, 0.2, 2.0),
        DVec3::new(0.2, 0.2, 2.0),
    ];
    assert!((second_spread(&square) - 0.1).abs() < 1e-12);
}
