//! The joint regressor (`body::regressor`) on the real MakeHuman assets:
//! held-out rest-pose error, error under random moderate poses, affine
//! invariances, serialisation.
//!
//! Needs `fixtures/makehuman/fetch` (or `$SCANBOOTH_MAKEHUMAN_DIR`); fails
//! loudly when the cache is missing.

mod common;

use common::SplitMix;
use glam::{DMat3, DQuat, DVec3, Vec3};
use scanbooth::body::assets::Assets;
use scanbooth::body::population::{PopulationOptions, generate_population};
use scanbooth::body::regressor::{
    FitOptions, JointRegressor, LARGE_SUPPORT_JOINTS, LARGE_SUPPORT_K,
};
use scanbooth::body::rig::RigFile;
use scanbooth::body::shape::Shaper;
use scanbooth::body::skeleton::{Pose, Skeleton};
use scanbooth::body::skinning::lbs;
use scanbooth::body::weights::SkinWeights;
use std::sync::OnceLock;

/// Seed of the held-out population (the training seed is `FitOptions`'s, 1).
const TEST_SEED: u64 = 77;

struct World {
    assets: Assets,
    shaper: Shaper,
    rig: RigFile,
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let assets = Assets::locate()
            .expect("MakeHuman assets missing: run `fixtures/makehuman/fetch` first");
        let shaper = Shaper::new(&assets).unwrap();
        let rig = RigFile::load(&assets.rig_json("cmu_mb")).unwrap();
        World {
            assets,
            shaper,
            rig,
        }
    })
}

/// A held-out body: full mesh, body positions, its rig skeleton (truth).
struct Body {
    body: Vec<Vec3>,
    skeleton: Skeleton,
}

fn held_out(count: usize) -> Vec<Body> {
    let w = world();
    let t = w.shaper.template();
    let people = generate_population(
        &w.shaper,
        &PopulationOptions {
            seed: TEST_SEED,
            ..Default::default()
        },
        count,
    )
    .unwrap();
    people
        .iter()
        .map(|p| {
            let full = w.shaper.shape(&p.shape).unwrap();
            let skeleton = Skeleton::from_rig(&w.rig, &full, |n| t.group_vertices(n)).unwrap();
            let body = t.body_to_full().iter().map(|&f| full[f as usize]).collect();
            Body { body, skeleton }
        })
        .collect()
}

/// Per-joint errors (m) of the regressor on rest-pose bodies.
fn rest_errors(reg: &JointRegressor, bodies: &[Body]) -> Vec<Vec<f64>> {
    bodies
        .iter()
        .map(|b| {
            let truth = reg
                .joints_from_bones(
                    &b.skeleton.bones.iter().map(|x| x.head).collect::<Vec<_>>(),
                    &b.skeleton.bones.iter().map(|x| x.tail).collect::<Vec<_>>(),
                )
                .unwrap();
            let got = reg.regress(&b.body).unwrap();
            truth
                .iter()
                .zip(&got)
                .map(|(t, g)| t.distance(g.as_dvec3()))
                .collect()
        })
        .collect()
}

fn mean_max(e: &[Vec<f64>]) -> (f64, f64) {
    let all: Vec<f64> = e.iter().flatten().copied().collect();
    (
        all.iter().sum::<f64>() / all.len() as f64,
        all.iter().copied().fold(0.0, f64::max),
    )
}

/// A random moderate pose of cmu_mb: upper arms and thighs up to 30° about a
/// random axis, elbows and knees flexed 0-60° about their local X (the sign
/// that flexes, found from the skeleton), everything else up to 10°.
fn random_pose(sk: &Skeleton, rng: &mut SplitMix) -> Pose {
    let mut pose = Pose::rest(sk.len());
    for (j, bone) in sk.bones.iter().enumerate() {
        let n = bone.name.as_str();
        let uniform = |rng: &mut SplitMix| (rng.f32() as f64 + 1.0) * 0.5;
        let q = if n.ends_with("ForeArm") || n.ends_with("Leg") && !n.ends_with("UpLeg") {
            // Flexion sign: the one that increases the angle between this
            // bone and its parent (elbows) / moves the tail backwards (knees).
            let parent = &sk.bones[bone.parent.unwrap()];
            let axis = bone.bone_to_world.rotation * DVec3::X;
            let dir = bone.tail - bone.head;
            let turned = DMat3::from_axis_angle(axis, 0.3) * dir;
            let flexes = if n.ends_with("ForeArm") {
                let up = parent.tail - parent.head;
                up.angle_between(turned) > up.angle_between(dir)
            } else {
                turned.z < dir.z
            };
            let sign = if flexes { 1.0 } else { -1.0 };
            DQuat::from_rotation_x(sign * uniform(rng) * 60f64.to_radians())
        } else {
            let limit: f64 = if n.ends_with("Arm") || n.ends_with("UpLeg") {
                30.0
            } else {
                10.0
            };
            let axis = DVec3::new(rng.f32() as f64, rng.f32() as f64, rng.f32() as f64)
                .normalize_or(DVec3::X);
            DQuat::from_axis_angle(axis, rng.f32() as f64 * limit.to_radians())
        };
        pose.local_rotations[j] = q;
    }
    pose
}

fn weights() -> &'static SkinWeights {
    static W: OnceLock<SkinWeights> = OnceLock::new();
    W.get_or_init(|| {
        let w = world();
        let names: Vec<&str> = w.rig.bones.iter().map(|b| b.name.as_str()).collect();
        SkinWeights::load(
            &w.assets.weights_json("cmu_mb"),
            w.shaper.template().full_to_body(),
            &names,
        )
        .unwrap()
    })
}

/// Per-joint errors (m) under `poses_per_body` random poses (LBS of each
/// body on its own rig skeleton; truth = the posed skeleton's joints).
fn pose_errors(reg: &JointRegressor, bodies: &[Body], poses_per_body: usize) -> Vec<Vec<f64>> {
    let mut rng = SplitMix(2027);
    let mut out = Vec::new();
    for b in bodies {
        for _ in 0..poses_per_body {
            let pose = random_pose(&b.skeleton, &mut rng);
            let posed = b.skeleton.pose(&pose).unwrap();
            let mesh = lbs(&b.body, weights(), &posed.skinning).unwrap();
            let truth = reg.joints_from_bones(&posed.heads, &posed.tails).unwrap();
            let got = reg.regress(&mesh).unwrap();
            out.push(
                truth
                    .iter()
                    .zip(&got)
                    .map(|(t, g)| t.distance(g.as_dvec3()))
                    .collect(),
            );
        }
    }
    out
}

fn worst_joints<'r>(reg: &'r JointRegressor, e: &[Vec<f64>], n: usize) -> Vec<(&'r str, f64)> {
    let mut per: Vec<(&str, f64)> = (0..reg.joints.len())
        .map(|j| {
            (
                reg.joints[j].name.as_str(),
                e.iter().map(|b| b[j]).sum::<f64>() / e.len() as f64 * 1e3,
            )
        })
        .collect();
    per.sort_by(|a, b| b.1.total_cmp(&a.1));
    per.truncate(n);
    per
}

fn regressor() -> &'static JointRegressor {
    static R: OnceLock<JointRegressor> = OnceLock::new();
    R.get_or_init(|| {
        let w = world();
        JointRegressor::fit_with_weights(&w.shaper, &w.rig, Some(weights()), &FitOptions::default())
            .unwrap()
    })
}

fn bodies() -> &'static [Body] {
    static B: OnceLock<Vec<Body>> = OnceLock::new();
    B.get_or_init(|| held_out(120))
}

#[test]
fn joints_are_deduplicated_and_weights_are_affine() {
    let reg = regressor();
    let rig = &world().rig;
    let bone = |n: &str| rig.bones.iter().position(|b| b.name == n).unwrap();
    assert_eq!(reg.joints.len(), 36, "{:?}", reg.joint_names());
    assert_eq!(reg.head_of(bone("Hips")), reg.head_of(bone("LHipJoint")));
    assert_eq!(reg.head_of(bone("Hips")), reg.head_of(bone("RHipJoint")));
    assert_eq!(reg.tail_of(bone("Hips")), reg.head_of(bone("LowerBack")));
    assert_eq!(reg.tail_of(bone("Neck")), reg.head_of(bone("Neck1")));
    assert_eq!(
        reg.joint_names()[reg.tail_of(bone("Head")).unwrap()],
        "Head.tail"
    );
    assert_eq!(reg.head_of(rig.bones.len()), None);
    for j in &reg.joints {
        let sum: f64 = j.weights.iter().map(|w| f64::from(w.1)).sum();
        assert!((sum - 1.0).abs() < 1e-5, "{}: Σw = {sum}", j.name);
        // Up to K/8 per octant (+ the defining skin vertices of a MEAN
        // joint); an octant can hold fewer skin vertices (above the crown).
        let range = if LARGE_SUPPORT_JOINTS.contains(&j.name.as_str()) {
            LARGE_SUPPORT_K..=LARGE_SUPPORT_K + 2
        } else {
            128..=258
        };
        assert!(
            range.contains(&j.weights.len()),
            "{}: {}",
            j.name,
            j.weights.len()
        );
    }
    let total: usize = reg.joints.iter().map(|j| j.weights.len()).sum();
    eprintln!("{total} weights, JSON {} bytes", reg.to_json().len());
    // A rigid motion of the mesh moves the joints with it.
    let body = &bodies()[0].body;
    let rot = DMat3::from_axis_angle(DVec3::new(0.3, 1.0, -0.2).normalize(), 1.1);
    let shift = DVec3::new(0.4, -1.2, 2.5);
    let moved: Vec<Vec3> = body
        .iter()
        .map(|p| (rot * p.as_dvec3() + shift).as_vec3())
        .collect();
    let a = reg.regress(body).unwrap();
    let b = reg.regress(&moved).unwrap();
    for (p, q) in a.iter().zip(&b) {
        let expect = rot * p.as_dvec3() + shift;
        assert!(expect.distance(q.as_dvec3()) < 2e-5, "{expect} vs {q}");
    }
    let err = reg.regress(&body[..100]).unwrap_err().to_string();
    assert!(
        err.contains("got 100 body positions, expected 13380"),
        "{err}"
    );
}

#[test]
fn held_out_rest_error_meets_goal() {
    let reg = regressor();
    let e = rest_errors(reg, bodies());
    let (mean, max) = mean_max(&e);
    eprintln!(
        "held-out rest pose, {} bodies × {} joints: mean {:.3} mm, max {:.3} mm; worst joints (mean mm) {:?}",
        e.len(),
        reg.joints.len(),
        mean * 1e3,
        max * 1e3,
        worst_joints(reg, &e, 4)
    );
    let (mean40, max40) = mean_max(&e[..40]);
    eprintln!(
        "  first 40 bodies: mean {:.3} mm, max {:.3} mm",
        mean40 * 1e3,
        max40 * 1e3
    );
    // The joint regressor's goal: mean < 2 mm, max < 5 mm over all 120 held-out
    // bodies (measured 0.15 mm / 4.2 mm with the trunk joints at K = 768;
    // at K = 512, 0.18 / 5.2 mm on the NHANES-tuned population, and K = 256
    // everywhere gave 0.34 / 7.0 mm on the earlier, slimmer one).
    assert!(mean < 2e-3, "mean {mean}");
    assert!(max < 5e-3, "max {max}");
}

#[test]
fn posed_error_guard_and_the_pose_term_matters() {
    let reg = regressor();
    let e = pose_errors(reg, &bodies()[..10], 2);
    let (mean, max) = mean_max(&e);
    eprintln!(
        "posed (LBS, 10 bodies × 2 random poses): mean {:.3} mm, max {:.3} mm; worst joints (mean mm) {:?}",
        mean * 1e3,
        max * 1e3,
        worst_joints(reg, &e, 5)
    );
    // Measured 0.24 mm / 2.6 mm (10 bodies × 2 poses; 0.34 / 3.5 mm with
    // K = 256 everywhere).
    assert!(mean < 1e-3, "mean {mean}");
    assert!(max < 5e-3, "max {max}");
    // Without the infinitesimal-pose term the rest fit does not follow pose.
    let w = world();
    let rest_only = JointRegressor::fit(&w.shaper, &w.rig, &FitOptions::default()).unwrap();
    let e0 = pose_errors(&rest_only, &bodies()[..10], 2);
    let (mean0, max0) = mean_max(&e0);
    eprintln!(
        "posed, rest-only fit (pose_weight unused): mean {:.3} mm, max {:.3} mm; worst {:?}",
        mean0 * 1e3,
        max0 * 1e3,
        worst_joints(&rest_only, &e0, 5)
    );
    assert!(mean0 > 3.0 * mean && max0 > 3.0 * max, "{mean0} {max0}");
}

#[test]
fn skeleton_from_body_matches_the_rig_skeleton() {
    let w = world();
    let reg = regressor();
    let b = &bodies()[1];
    // from_joints on the rig's own joints reproduces from_rig exactly.
    let heads: Vec<DVec3> = b.skeleton.bones.iter().map(|x| x.head).collect();
    let tails: Vec<DVec3> = b.skeleton.bones.iter().map(|x| x.tail).collect();
    assert_eq!(
        Skeleton::from_joints(&w.rig, &heads, &tails).unwrap(),
        b.skeleton
    );
    let err = Skeleton::from_joints(&w.rig, &heads[1..], &tails)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bone heads") && err.contains("expected 31, found 30"),
        "{err}"
    );
    // The regressed skeleton: joints within the rest bound, frames close.
    let sk = reg.skeleton_from_body(&w.rig, &b.body).unwrap();
    assert_eq!(sk.bone_names(), b.skeleton.bone_names());
    let mut worst_deg = 0.0f64;
    for (x, y) in sk.bones.iter().zip(&b.skeleton.bones) {
        assert!(
            x.head.distance(y.head) < 8e-3 && x.tail.distance(y.tail) < 8e-3,
            "{}",
            x.name
        );
        let r = x.bone_to_world.rotation.transpose() * y.bone_to_world.rotation;
        let deg = DQuat::from_mat3(&r)
            .angle_between(DQuat::IDENTITY)
            .to_degrees();
        worst_deg = worst_deg.max(deg);
    }
    eprintln!("regressed vs rig bone frames: worst {worst_deg:.2}°");
    // Measured 3.6° (short finger bones); the frames follow the joints.
    assert!(worst_deg < 5.0, "{worst_deg}");
    let mut other = w.rig.clone();
    other.bones.swap(3, 4);
    let err = reg
        .skeleton_from_body(&other, &b.body)
        .unwrap_err()
        .to_string();
    assert!(err.contains("not the 31 bones"), "{err}");
}

#[test]
fn json_round_trip_and_validation() {
    let reg = regressor();
    let text = reg.to_json();
    assert!(!text.contains('\n'));
    let back = JointRegressor::from_json(&text, "reg.json").unwrap();
    assert_eq!(&back, reg);

    let mut bad = reg.clone();
    bad.joints[2].weights[0].1 += 0.5;
    let err = JointRegressor::from_json(&bad.to_json(), "reg.json")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("reg.json") && err.contains("joints[2].weights") && err.contains("sum"),
        "{err}"
    );
    let mut bad = reg.clone();
    bad.joints[5].weights[3].0 = 13380;
    let err = JointRegressor::from_json(&bad.to_json(), "reg.json")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("joints[5].weights") && err.contains("vertex 13380 out of range"),
        "{err}"
    );
    let mut bad = reg.clone();
    bad.tails.pop();
    let err = JointRegressor::from_json(&bad.to_json(), "reg.json")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`tails`") && err.contains("30 entries"),
        "{err}"
    );
    let err = JointRegressor::from_json("{\"bones\": 3}", "reg.json")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("reg.json") && err.contains("invalid type"),
        "{err}"
    );
}

#[test]
fn fit_rejects_bad_options() {
    let w = world();
    for (o, needle) in [
        (
            FitOptions {
                support_k: 0,
                ..Default::default()
            },
            "support_k = 0",
        ),
        (
            FitOptions {
                train_count: 0,
                ..Default::default()
            },
            "train_count = 0",
        ),
        (
            FitOptions {
                ridge: 0.0,
                ..Default::default()
            },
            "ridge = 0",
        ),
        (
            FitOptions {
                pose_weight: -1.0,
                ..Default::default()
            },
            "pose_weight = -1",
        ),
        (
            FitOptions {
                support_overrides: vec![("Neck2.head".into(), 300)],
                ..Default::default()
            },
            "support override (Neck2.head, 300): expected a joint of the rig",
        ),
        (
            FitOptions {
                support_overrides: vec![("Neck1.head".into(), 20000)],
                ..Default::default()
            },
            "1 ≤ K ≤ 13380",
        ),
    ] {
        let err = JointRegressor::fit(&w.shaper, &w.rig, &o)
            .unwrap_err()
            .to_string();
        assert!(err.contains(needle), "{err}");
    }
}
