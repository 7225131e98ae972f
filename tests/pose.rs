//! Semantic poses move the body the way their names say, on both MakeHuman
//! rigs; the relaxed-pose generator is seeded; ground truth poses with DQS.

use glam::DVec3;
use scanbooth::body::assets::Assets;
use scanbooth::body::pose::{PoseParams, PoseVariation, Poser, Skinning};
use scanbooth::body::skeleton::Skeleton;
use scanbooth::body::template::Template;

struct Rigs {
    template: Template,
    cmu: Poser,
    default: Poser,
}

fn rigs() -> Rigs {
    let assets = Assets::locate().expect("MakeHuman assets: run fixtures/makehuman/fetch");
    let template = Template::load(&assets).unwrap();
    let cmu = Poser::load(&assets, &template, "cmu_mb").unwrap();
    let default = Poser::load(&assets, &template, "default").unwrap();
    Rigs {
        template,
        cmu,
        default,
    }
}

/// World position of a bone's head after posing.
fn head_after(skel: &Skeleton, params: &PoseParams, bone: &str) -> DVec3 {
    let posed = skel.pose(&params.to_pose(skel).unwrap()).unwrap();
    posed.heads[skel.bone_index(bone).unwrap()]
}

fn bone_head(skel: &Skeleton, bone: &str) -> DVec3 {
    skel.bones[skel.bone_index(bone).unwrap()].head
}

#[test]
fn actions_move_the_body_as_named_on_both_rigs() {
    let r = rigs();
    let full = r.template.full_positions();
    // (rig, hand, elbow, ankle, neck top, left shoulder) bone names.
    let cases = [
        (
            &r.cmu,
            ["LeftHand", "RightHand"],
            ["LeftFoot", "RightFoot"],
            "Head",
            ["LeftArm", "RightArm"],
        ),
        (
            &r.default,
            ["wrist.L", "wrist.R"],
            ["foot.L", "foot.R"],
            "head",
            ["upperarm01.L", "upperarm01.R"],
        ),
    ];
    for (poser, hands, feet, head, arms) in cases {
        let skel = poser.skeleton(&r.template, full).unwrap();
        // +X is the body's left.
        assert!(bone_head(&skel, hands[0]).x > 0.2 && bone_head(&skel, hands[1]).x < -0.2);
        for side in 0..2 {
            let out = if side == 0 { 1.0 } else { -1.0 };
            let rest_hand = bone_head(&skel, hands[side]);
            let mut p = PoseParams::default();
            p.arm_abduction[side] = 20.0;
            let h = head_after(&skel, &p, hands[side]);
            assert!(
                h.y > rest_hand.y + 0.05 && (h.x - rest_hand.x) * out > 0.0,
                "abduction {side}: {rest_hand} -> {h}"
            );
            let mut p = PoseParams::default();
            p.arm_flexion[side] = 20.0;
            assert!(
                head_after(&skel, &p, hands[side]).z > rest_hand.z + 0.05,
                "arm flexion {side}"
            );
            let mut p = PoseParams::default();
            p.elbow_flexion[side] = 30.0;
            let h = head_after(&skel, &p, hands[side]);
            assert!(
                h.y > rest_hand.y + 0.03,
                "elbow flexion {side} raises the hand: {rest_hand} -> {h}"
            );
            // The other hand does not move.
            let other = hands[1 - side];
            assert!((head_after(&skel, &p, other) - bone_head(&skel, other)).length() < 1e-9);

            let rest_foot = bone_head(&skel, feet[side]);
            let mut p = PoseParams::default();
            p.hip_abduction[side] = 10.0;
            let f = head_after(&skel, &p, feet[side]);
            assert!(
                (f.x - rest_foot.x) * out > 0.05,
                "hip abduction {side}: {rest_foot} -> {f}"
            );
            let mut p = PoseParams::default();
            p.hip_flexion[side] = 20.0;
            let f = head_after(&skel, &p, feet[side]);
            assert!(
                f.z > rest_foot.z + 0.15 && f.y > rest_foot.y + 0.02,
                "hip flexion {side} swings the foot forward: {rest_foot} -> {f}"
            );
            let other = feet[1 - side];
            assert!((head_after(&skel, &p, other) - bone_head(&skel, other)).length() < 1e-9);
            let mut p = PoseParams::default();
            p.knee_flexion[side] = 30.0;
            let f = head_after(&skel, &p, feet[side]);
            assert!(
                f.z < rest_foot.z - 0.05,
                "knee flexion {side} moves the foot back: {rest_foot} -> {f}"
            );
        }
        // The body turn: 90° to the left turns the left hand (at +X) to −Z
        // about the vertical, and keeps every height.
        let p = PoseParams {
            body_turn: 90.0,
            ..Default::default()
        };
        let hand = bone_head(&skel, hands[0]);
        let turned = head_after(&skel, &p, hands[0]);
        let root = skel
            .bones
            .iter()
            .find(|b| b.parent.is_none())
            .map(|b| b.head)
            .unwrap();
        let (rel, rel_t) = (hand - root, turned - root);
        assert!(
            (rel_t - DVec3::new(rel.z, rel.y, -rel.x)).length() < 1e-9,
            "body turn: {hand} -> {turned}"
        );
        let rest_head = bone_head(&skel, head);
        let p = PoseParams {
            torso_lean: 10.0,
            ..Default::default()
        };
        assert!(head_after(&skel, &p, head).z > rest_head.z + 0.05, "lean");
        let p = PoseParams {
            torso_tilt: 10.0,
            ..Default::default()
        };
        assert!(head_after(&skel, &p, head).x > rest_head.x + 0.05, "tilt");
        let p = PoseParams {
            torso_twist: 15.0,
            ..Default::default()
        };
        let left_shoulder = bone_head(&skel, arms[0]);
        assert!(
            head_after(&skel, &p, arms[0]).z < left_shoulder.z - 0.02,
            "twist to the left"
        );
    }
}

#[test]
fn elbow_flexion_is_the_stated_angle() {
    let r = rigs();
    let skel = r
        .cmu
        .skeleton(&r.template, r.template.full_positions())
        .unwrap();
    let (arm, fore) = (
        skel.bone_index("LeftArm").unwrap(),
        skel.bone_index("LeftForeArm").unwrap(),
    );
    let dirs = |params: &PoseParams| {
        let posed = skel.pose(&params.to_pose(&skel).unwrap()).unwrap();
        (
            posed.tails[arm] - posed.heads[arm],
            posed.tails[fore] - posed.heads[fore],
        )
    };
    let (upper0, fore0) = dirs(&PoseParams::default());
    let mut p = PoseParams::default();
    p.elbow_flexion[0] = 40.0;
    let (upper1, fore1) = dirs(&p);
    // The forearm turns by exactly the angle about its hinge (its local X,
    // perpendicular to the bone) and the upper arm stays.
    assert!((fore0.angle_between(fore1).to_degrees() - 40.0).abs() < 1e-6);
    assert!((upper0 - upper1).length() < 1e-12);
    // The hinge is not exactly perpendicular to the upper arm, so the
    // elbow angle opens by a little less.
    let opened =
        upper1.angle_between(fore1).to_degrees() - upper0.angle_between(fore0).to_degrees();
    assert!((35.0..=40.0).contains(&opened), "elbow opened by {opened}°");
}

#[test]
fn relaxed_pose_generator_is_seeded_and_bounded() {
    let v = PoseVariation::default();
    assert_eq!(v.sample(3), v.sample(3));
    assert_ne!(v.sample(3), v.sample(4));
    let set = v.sample_set(9, 4);
    assert_eq!(set.len(), 4);
    assert_ne!(set[0], set[1]);
    for i in 0..200 {
        let p = v.sample(i);
        for side in 0..2 {
            assert!(p.arm_abduction[side].abs() <= 15.0);
            assert!((0.0..=25.0).contains(&p.elbow_flexion[side]));
            assert!((0.0..=8.0).contains(&p.hip_abduction[side]));
        }
        assert!(p.torso_twist.abs() <= 12.0 && p.head_nod.abs() <= 18.0);
    }
}

#[test]
fn ground_truth_dqs_pose_keeps_rest_at_zero_and_moves_the_arms() {
    let r = rigs();
    let full = r.template.full_positions();
    let rest = r
        .default
        .pose_body(&r.template, full, &PoseParams::default(), Skinning::Dqs)
        .unwrap();
    let base = r.template.body_mesh(full).unwrap();
    let max_rest = rest
        .mesh
        .positions
        .iter()
        .zip(&base.positions)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0f32, f32::max);
    assert!(max_rest < 1e-6, "rest pose moved a vertex by {max_rest} m");
    let posed = r
        .default
        .pose_body(
            &r.template,
            full,
            &PoseVariation::default().sample(1),
            Skinning::Dqs,
        )
        .unwrap();
    assert_eq!(posed.mesh.triangles, base.triangles);
    let moved = posed
        .mesh
        .positions
        .iter()
        .zip(&base.positions)
        .filter(|(a, b)| (**a - **b).length() > 0.01)
        .count();
    assert!(
        moved > 1000,
        "only {moved} vertices moved by more than 1 cm"
    );
    posed.mesh.validate().unwrap();
}
