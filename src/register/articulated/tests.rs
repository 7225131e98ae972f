//! Unit tests of the articulated ICP: analytic Jacobians against finite
//! differences (uniform and length scales), forward kinematics of a length
//! stretch, the rest pose, the recovery of a bent and moved chain, and the
//! errors naming the bad field.

use super::*;
use crate::body::rig::RigFile;
use crate::body::skeleton::Skeleton;
use crate::geom::PointCloud;

/// A two-bone chain along +Y (root 0 → 1 m, child 1 → 2 m) and an
/// elliptic tube of vertices around it (not rotationally symmetric, so
/// twists are observable), weighted to the nearer bone with a blend in
/// between.
fn chain() -> (ArticulatedIcp, Vec<Vec3>) {
    let text = r#"{
      "root": {"head": {"strategy": "VERTEX", "vertex_index": 0},
               "tail": {"strategy": "VERTEX", "vertex_index": 1}, "parent": "", "roll": 0.0},
      "tip":  {"head": {"strategy": "VERTEX", "vertex_index": 1},
               "tail": {"strategy": "VERTEX", "vertex_index": 2}, "parent": "root", "roll": 0.0}
    }"#;
    let rig = RigFile::parse(text, "chain").unwrap();
    let heads = [DVec3::ZERO, DVec3::Y];
    let tails = [DVec3::Y, DVec3::Y * 2.0];
    let sk = Skeleton::from_joints(&rig, &heads, &tails).unwrap();
    let mut positions = Vec::new();
    let mut lists = Vec::new();
    for i in 0..=200 {
        let y = i as f32 * 0.01;
        for a in 0..8 {
            let angle = a as f32 * std::f32::consts::FRAC_PI_4;
            let (x, z) = (0.15 * angle.cos(), 0.06 * angle.sin());
            positions.push(Vec3::new(x, y, z));
            let w = ((y - 0.9) / 0.2).clamp(0.0, 1.0) as f64;
            let mut l = Vec::new();
            if w < 1.0 {
                l.push((0u32, 1.0 - w));
            }
            if w > 0.0 {
                l.push((1u32, w));
            }
            lists.push(l);
        }
    }
    let normals: Vec<Vec3> = positions
        .iter()
        .map(|p| Vec3::new(p.x / 0.0225, 0.0, p.z / 0.0036).normalize())
        .collect();
    let weights = SkinWeights::from_lists(lists, 2).unwrap();
    let model = ArticulatedIcp::new(
        &positions,
        &normals,
        &sk,
        &weights,
        ArticulatedOptions {
            stages: vec![ArticulatedStage {
                free_bones: None,
                scales: false,
                iterations: 60,
                max_distance_m: 0.3,
                vertex_stride: 1,
            }],
            tolerance: 1e-9,
            scale_mode: BoneScale::Uniform,
            ..Default::default()
        },
    )
    .unwrap();
    (model, positions)
}

/// A three-bone chain along +Y (0 → 0.7 → 1.4 → 2 m) around the same
/// elliptic tube, blended ±0.1 m about each joint, with `mode` scales.
fn chain3(mode: BoneScale) -> ArticulatedIcp {
    let text = r#"{
      "a": {"head": {"strategy": "VERTEX", "vertex_index": 0},
            "tail": {"strategy": "VERTEX", "vertex_index": 1}, "parent": "", "roll": 0.0},
      "b": {"head": {"strategy": "VERTEX", "vertex_index": 1},
            "tail": {"strategy": "VERTEX", "vertex_index": 2}, "parent": "a", "roll": 0.0},
      "c": {"head": {"strategy": "VERTEX", "vertex_index": 2},
            "tail": {"strategy": "VERTEX", "vertex_index": 3}, "parent": "b", "roll": 0.0}
    }"#;
    let rig = RigFile::parse(text, "chain3").unwrap();
    let joints = [0.0, 0.7, 1.4, 2.0];
    let heads: Vec<DVec3> = joints[..3].iter().map(|&y| DVec3::Y * y).collect();
    let tails: Vec<DVec3> = joints[1..].iter().map(|&y| DVec3::Y * y).collect();
    let sk = Skeleton::from_joints(&rig, &heads, &tails).unwrap();
    let mut positions = Vec::new();
    let mut lists = Vec::new();
    for i in 0..=200 {
        let y = i as f64 * 0.01;
        for a in 0..8 {
            let angle = a as f64 * std::f64::consts::FRAC_PI_4;
            positions.push(Vec3::new(
                (0.15 * angle.cos()) as f32,
                y as f32,
                (0.06 * angle.sin()) as f32,
            ));
            // Partition of unity from two ramps at 0.7 and 1.4 m.
            let r1 = ((y - 0.6) / 0.2).clamp(0.0, 1.0);
            let r2 = ((y - 1.3) / 0.2).clamp(0.0, 1.0);
            let w = [1.0 - r1, r1 - r2, r2];
            lists.push(
                (0..3u32)
                    .filter(|&b| w[b as usize] > 0.0)
                    .map(|b| (b, w[b as usize]))
                    .collect(),
            );
        }
    }
    let normals: Vec<Vec3> = positions
        .iter()
        .map(|p| Vec3::new(p.x / 0.0225, 0.0, p.z / 0.0036).normalize())
        .collect();
    let weights = SkinWeights::from_lists(lists, 3).unwrap();
    ArticulatedIcp::new(
        &positions,
        &normals,
        &sk,
        &weights,
        ArticulatedOptions {
            stages: vec![ArticulatedStage {
                free_bones: None,
                scales: true,
                iterations: 10,
                max_distance_m: 0.3,
                vertex_stride: 1,
            }],
            scale_mode: mode,
            point_to_point_weight: 0.0,
            prior_rotation: 0.0,
            prior_scale: 0.0,
            ..Default::default()
        },
    )
    .unwrap()
}

#[test]
fn analytic_jacobian_matches_finite_differences_for_both_scale_modes() {
    for mode in [
        BoneScale::Uniform,
        BoneScale::Length,
        BoneScale::LengthOf(vec!["b".into()]),
        BoneScale::LengthOf(vec!["c".into()]),
    ] {
        let m = chain3(mode.clone());
        let mut pose = ArticulatedPose::rest(3);
        pose.translation = DVec3::new(0.1, -0.2, 0.05);
        pose.rotations[0] = DQuat::from_scaled_axis(DVec3::new(0.1, 0.3, -0.2));
        pose.rotations[1] = DQuat::from_scaled_axis(DVec3::new(0.4, -0.1, 0.2));
        pose.rotations[2] = DQuat::from_scaled_axis(DVec3::new(-0.2, 0.3, 0.1));
        pose.log_scales = vec![0.1, -0.05, 0.15];
        let fk = m.forward_kinematics(&pose);
        let (posed, _) = m.skin(&fk);
        let active = vec![true; m.unknowns()];
        let n = m.unknowns();
        // Vertices blended a/b (y = 0.65), b/c (y = 1.38), on c alone
        // (y = 1.8): every unknown moves at least one of them.
        for v in [8 * 65 + 3, 8 * 138 + 1, 8 * 180 + 6] {
            let pair = Pair {
                vertex: v,
                target: posed[v] + DVec3::new(0.01, 0.02, -0.03),
                normal: DVec3::new(0.3, 0.4, 0.866).normalize(),
                weight: 1.0,
            };
            let (jtj, jtr) = m.normal_equations(&pose, &fk, &posed, &[pair], &active);
            let r0 = pair.normal.dot(posed[v] - pair.target);
            let h = 1e-6;
            for a in 0..n {
                let mut step = vec![0.0; n];
                step[a] = h;
                let p1 = m.apply_step(&pose, &fk, &step);
                let r1 = pair
                    .normal
                    .dot(m.skin(&m.forward_kinematics(&p1)).0[v] - pair.target);
                let numeric = (r1 - r0) / h;
                let analytic = jtr[a] / r0;
                assert!(
                    (numeric - analytic).abs() < 1e-4,
                    "{mode:?}, vertex {v}, unknown {a}: numeric {numeric}, analytic {analytic}"
                );
                assert!((jtj[a * n + a] - analytic * analytic).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn a_length_scale_stretches_along_the_bone_and_shifts_the_child() {
    let m = chain3(BoneScale::Length);
    let mut pose = ArticulatedPose::rest(3);
    pose.log_scales[1] = 0.2f64.ln_1p(); // bone b 20 % longer
    let got = m.posed_vertices(&pose).unwrap();
    let rest = m.posed_vertices(&ArticulatedPose::rest(3)).unwrap();
    // On b alone (y = 1.0, 0.3 m above b's head at 0.7): y → 0.7 + 1.2 · 0.3,
    // girth unchanged; on c alone (y = 1.8): shifted by 0.2 · 0.7 m.
    for a in 0..8 {
        let (vb, vc) = (8 * 100 + a, 8 * 180 + a);
        let db = got[vb] - rest[vb];
        let dc = got[vc] - rest[vc];
        assert!((db - Vec3::Y * 0.06).length() < 1e-5, "b: {db}");
        assert!((dc - Vec3::Y * 0.14).length() < 1e-5, "c: {dc}");
    }
    // The root's scale stays uniform: the whole chain grows about its head.
    let mut pose = ArticulatedPose::rest(3);
    pose.log_scales[0] = 0.1f64.ln_1p();
    let got = m.posed_vertices(&pose).unwrap();
    for (g, r) in got.iter().zip(&rest) {
        assert!((*g - *r * 1.1).length() < 1e-5, "{g} vs {r}");
    }
}

#[test]
fn rest_pose_reproduces_the_rest_vertices() {
    let (model, positions) = chain();
    let got = model.posed_vertices(&ArticulatedPose::rest(2)).unwrap();
    for (a, b) in got.iter().zip(&positions) {
        assert!((*a - *b).length() < 1e-6, "{a} vs {b}");
    }
}

#[test]
fn analytic_jacobian_matches_finite_differences() {
    let (model, _) = chain();
    let mut pose = ArticulatedPose::rest(2);
    pose.translation = DVec3::new(0.1, -0.2, 0.05);
    pose.rotations[0] = DQuat::from_scaled_axis(DVec3::new(0.1, 0.3, -0.2));
    pose.rotations[1] = DQuat::from_scaled_axis(DVec3::new(0.4, -0.1, 0.2));
    pose.log_scales = vec![0.1, -0.05];
    let fk = model.forward_kinematics(&pose);
    let (posed, _) = model.skin(&fk);
    let active = vec![true; model.unknowns()];
    // One point-to-plane pair on a blended vertex; no point-to-point, no prior.
    let mut m = model.clone();
    m.options.point_to_point_weight = 0.0;
    m.options.prior_rotation = 0.0;
    m.options.prior_scale = 0.0;
    let v = 8 * 100 + 3; // y = 1.0, blended 50/50
    let pair = Pair {
        vertex: v,
        target: posed[v] + DVec3::new(0.01, 0.02, -0.03),
        normal: DVec3::new(0.3, 0.4, 0.866).normalize(),
        weight: 1.0,
    };
    let (jtj, jtr) = m.normal_equations(&pose, &fk, &posed, &[pair], &active);
    let n = m.unknowns();
    let r0 = pair.normal.dot(posed[v] - pair.target);
    let h = 1e-6;
    for a in 0..n {
        let mut step = vec![0.0; n];
        step[a] = h;
        let p1 = m.apply_step(&pose, &fk, &step);
        let fk1 = m.forward_kinematics(&p1);
        let r1 = pair.normal.dot(m.skin(&fk1).0[v] - pair.target);
        let numeric = (r1 - r0) / h;
        // Jᵀr = J r0 for one row.
        let analytic = jtr[a] / r0;
        assert!(
            (numeric - analytic).abs() < 1e-4,
            "unknown {a}: numeric {numeric}, analytic {analytic}"
        );
        assert!((jtj[a * n + a] - analytic * analytic).abs() < 1e-9);
    }
}

#[test]
fn a_bent_and_moved_chain_is_recovered_up_to_sliding_along_the_tube() {
    let (model, positions) = chain();
    let mut truth = ArticulatedPose::rest(2);
    truth.translation = DVec3::new(0.05, 0.02, -0.04);
    truth.rotations[0] = DQuat::from_scaled_axis(DVec3::new(0.1, 0.0, 0.15));
    truth.rotations[1] = DQuat::from_scaled_axis(DVec3::new(0.35, 0.0, 0.0));
    let target_pos = model.posed_vertices(&truth).unwrap();
    let fk = model.forward_kinematics(&truth);
    let (_, tn) = model.skin(&fk);
    let mut target = PointCloud::from_positions(target_pos.clone());
    target.normals = Some(tn.iter().map(|n| n.as_vec3()).collect());
    let mut start = ArticulatedPose::rest(2);
    start.translation = DVec3::new(0.05, 0.02, -0.04);
    let fit = model.align(&target, Some(&start)).unwrap();
    let worst = fit
        .vertices
        .iter()
        .zip(&target_pos)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0f32, f32::max);
    let moved = positions
        .iter()
        .zip(&target_pos)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0f32, f32::max);
    assert!(moved > 0.2, "the test pose moves vertices by {moved} m");
    let mean = fit
        .vertices
        .iter()
        .zip(&target_pos)
        .map(|(a, b)| (*a - *b).length())
        .sum::<f32>()
        / target_pos.len() as f32;
    eprintln!("chain: moved {moved} m, recovered to mean {mean} m, worst {worst} m");
    // The target is the vertex set itself (rings 1 cm apart): closest
    // points can settle a ring or two off along the tube (ICP aliasing),
    // measured 1.9 cm mean, 2.0 cm worst (a near-uniform shift along
    // the open tube); the surface itself is matched.
    assert!(worst < 0.025, "worst vertex error {worst} m");
    assert!(mean < 0.025, "mean vertex error {mean} m");
    let last = fit.iterations.last().map_or(1.0, |it| it.mean_distance_m);
    assert!(last < 3e-3, "mean distance to the target {last} m");
}

#[test]
fn bad_inputs_name_the_field() {
    let (model, positions) = chain();
    let cloud = PointCloud::from_positions(positions.clone());
    let e = model.align(&cloud, None).unwrap_err().to_string();
    assert!(e.contains("target.normals"), "{e}");
    let e = model
        .align(&cloud, Some(&ArticulatedPose::rest(3)))
        .unwrap_err()
        .to_string();
    assert!(e.contains("target.normals"), "{e}");
    let mut with_normals = cloud.clone();
    with_normals.normals = Some(vec![Vec3::Y; positions.len()]);
    let e = model
        .align(&with_normals, Some(&ArticulatedPose::rest(3)))
        .unwrap_err()
        .to_string();
    assert!(e.contains("expected 2, found 3"), "{e}");
    let mut opts = ArticulatedOptions::default();
    opts.stages[0].free_bones = Some(vec!["NoSuchBone".into()]);
    let mut m = model.clone();
    m.options = opts;
    let e = m.check_options().unwrap_err().to_string();
    assert!(
        e.contains("stages[0].free_bones") && e.contains("NoSuchBone"),
        "{e}"
    );
    let e = model
        .with_options(ArticulatedOptions {
            scale_mode: BoneScale::LengthOf(vec!["tip".into(), "Femur".into()]),
            ..model.options().clone()
        })
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("scale_mode") && e.contains("Femur"), "{e}");
}
