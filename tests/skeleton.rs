//! Skeleton, forward kinematics, weights and skinning on the real MakeHuman
//! assets (base.obj, rig.cmu_mb.json / rig.default.json and their weights).
//!
//! Needs `fixtures/makehuman/fetch` (or `$SCANBOOTH_MAKEHUMAN_DIR`); fails
//! loudly when the cache is missing.

use glam::{DQuat, DVec3, Vec3};
use scanbooth::body::rig::{JointRef, RigFile};
use scanbooth::body::skeleton::{Pose, Skeleton, blender_to_ours, ours_to_blender};
use scanbooth::body::skinning::{dqs, lbs};
use scanbooth::body::weights::SkinWeights;
use scanbooth::geom::{RigidTransform, orthonormality_error};
use scanbooth::io::obj::{ObjData, read_obj};
use std::f64::consts::FRAC_PI_2;
use std::io::BufRead;
use std::path::PathBuf;
use std::sync::OnceLock;

const BODY_VERTICES: usize = 13380;

fn cache_dir() -> PathBuf {
    let dir = std::env::var_os("SCANBOOTH_MAKEHUMAN_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/makehuman/cache")
        });
    assert!(
        dir.join("3dobjs/base.obj").is_file(),
        "MakeHuman assets missing in {}: run `fixtures/makehuman/fetch` first",
        dir.display()
    );
    dir
}

struct Assets {
    obj: ObjData,
    /// Full-mesh positions in metres.
    positions_m: Vec<Vec3>,
    /// Body group's full indices.
    body: Vec<u32>,
}

fn assets() -> &'static Assets {
    static ASSETS: OnceLock<Assets> = OnceLock::new();
    ASSETS.get_or_init(|| {
        let obj = read_obj(&cache_dir().join("3dobjs/base.obj")).unwrap();
        let positions_m = obj.positions.iter().map(|p| *p * 0.1).collect();
        let body = obj.group("body").unwrap().vertices.clone();
        Assets {
            obj,
            positions_m,
            body,
        }
    })
}

struct Rigged {
    rig: RigFile,
    skeleton: Skeleton,
    weights: SkinWeights,
    rest_body: Vec<Vec3>,
}

fn load_rig(name: &str) -> Rigged {
    let a = assets();
    let dir = cache_dir().join("rigs/standard");
    let rig = RigFile::load(&dir.join(format!("rig.{name}.json"))).unwrap();
    let skeleton = skeleton_on(&rig, &a.positions_m);
    let map = SkinWeights::full_to_body_map(a.positions_m.len(), &a.body).unwrap();
    let weights = SkinWeights::load(
        &dir.join(format!("weights.{name}.json")),
        &map,
        &skeleton.bone_names(),
    )
    .unwrap();
    let rest_body = a.body.iter().map(|&i| a.positions_m[i as usize]).collect();
    Rigged {
        rig,
        skeleton,
        weights,
        rest_body,
    }
}

fn skeleton_on(rig: &RigFile, positions_m: &[Vec3]) -> Skeleton {
    let obj = &assets().obj;
    Skeleton::from_rig(rig, positions_m, |name| {
        obj.group(name).map(|g| g.vertices.as_slice())
    })
    .unwrap()
}

fn cmu() -> &'static Rigged {
    static R: OnceLock<Rigged> = OnceLock::new();
    R.get_or_init(|| load_rig("cmu_mb"))
}

fn default_rig() -> &'static Rigged {
    static R: OnceLock<Rigged> = OnceLock::new();
    R.get_or_init(|| load_rig("default"))
}

/// Adds `factor ×` a `.target.gz` (lines `index dx dy dz`, decimetres) to
/// positions in metres.
fn add_target(positions_m: &mut [Vec3], name: &str, factor: f32) {
    let path = cache_dir().join("targets/macrodetails").join(name);
    let file = std::fs::File::open(&path).unwrap();
    let reader = std::io::BufReader::new(flate2::read::GzDecoder::new(file));
    for line in reader.lines() {
        let line = line.unwrap();
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: Vec<&str> = line.split_whitespace().collect();
        let i: usize = v[0].parse().unwrap();
        let d = Vec3::new(
            v[1].parse().unwrap(),
            v[2].parse().unwrap(),
            v[3].parse().unwrap(),
        );
        positions_m[i] += d * (0.1 * factor);
    }
}

/// MakeHuman's default character: all macros 0.5 (the universal
/// young/average/average targets are empty), race 1/3 each, gender 0.5:
/// base + Σ_race ⅙ (race-female-young + race-male-young).
fn default_character_m() -> Vec<Vec3> {
    let mut p = assets().positions_m.clone();
    for race in ["african", "asian", "caucasian"] {
        for gender in ["female", "male"] {
            add_target(
                &mut p,
                &format!("{race}-{gender}-young.target.gz"),
                1.0 / 6.0,
            );
        }
    }
    p
}

#[test]
fn body_group_is_the_first_13380_vertices() {
    let a = assets();
    assert_eq!(a.positions_m.len(), 19158);
    assert_eq!(a.body.len(), BODY_VERTICES);
    assert!(a.body.iter().enumerate().all(|(i, &v)| v as usize == i));
}

#[test]
fn rigs_load_with_expected_bones_and_parents() {
    for (r, count, root) in [(cmu(), 31, "Hips"), (default_rig(), 163, "root")] {
        assert_eq!(r.rig.bones.len(), count);
        assert_eq!(r.skeleton.len(), count);
        assert_eq!(r.skeleton.bones[0].name, root);
        assert_eq!(r.skeleton.bones[0].parent, None);
        for (j, b) in r.skeleton.bones.iter().enumerate().skip(1) {
            let p = b.parent.unwrap();
            assert!(p < j, "{} has parent index {p} ≥ {j}", b.name);
        }
        assert_eq!(r.skeleton.bone_index(root), Some(0));
    }
    let cmu = &cmu().skeleton;
    let fore = cmu.bone_index("LeftForeArm").unwrap();
    let arm = cmu.bone_index("LeftArm").unwrap();
    let hand = cmu.bone_index("LeftHand").unwrap();
    assert_eq!(cmu.bones[fore].parent, Some(arm));
    assert_eq!(cmu.bones[hand].parent, Some(fore));
    // The rigs use all three strategies between them.
    let all: Vec<&JointRef> = default_rig()
        .rig
        .bones
        .iter()
        .flat_map(|b| [&b.head, &b.tail])
        .collect();
    assert!(all.iter().any(|j| matches!(j, JointRef::Cube(_))));
    assert!(all.iter().any(|j| matches!(j, JointRef::Mean(_))));
    assert!(all.iter().any(|j| matches!(j, JointRef::Vertex(_))));
}

/// Max distance (m) between our joints (converted to Blender coordinates)
/// and the files' `default_position`, over CUBE joints and over all joints.
fn default_position_error(rig: &RigFile, skeleton: &Skeleton) -> (f64, f64) {
    let (mut cube, mut all) = (0.0f64, 0.0f64);
    for (def, bone) in rig.bones.iter().zip(&skeleton.bones) {
        for (joint, ours, given) in [
            (&def.head, bone.head, def.head_default_blender),
            (&def.tail, bone.tail, def.tail_default_blender),
        ] {
            let d = (ours_to_blender(ours) - given.unwrap()).length();
            all = all.max(d);
            if matches!(joint, JointRef::Cube(_)) {
                cube = cube.max(d);
            }
        }
    }
    (cube, all)
}

#[test]
fn joints_match_default_positions_of_the_default_character() {
    let shaped = default_character_m();
    for r in [cmu(), default_rig()] {
        let sk = skeleton_on(&r.rig, &shaped);
        let (cube, all) = default_position_error(&r.rig, &sk);
        eprintln!(
            "{}: max |ours − default_position| CUBE {cube:.2e} m, all {all:.2e} m",
            r.rig.source
        );
        // CUBE joints agree to float rounding; MEAN and VERTEX joints of the
        // files' default character sit up to 2 mm off (a default modifier we
        // do not apply moves a few vertices; see docs/skeleton.md).
        assert!(cube < 1e-5, "CUBE joints off by {cube} m");
        assert!(all < 2.5e-3, "joints off by {all} m");
        // The raw base mesh is a different body: cm-level differences.
        let (_, raw) = default_position_error(&r.rig, &r.skeleton);
        eprintln!("{}: unshaped base.obj, all {raw:.3} m", r.rig.source);
        assert!(raw > 0.01 && raw < 0.1, "{raw}");
    }
    // The conversion is a proper rotation and its own inverse's inverse.
    let p = DVec3::new(0.3, -0.2, 0.1);
    assert!((blender_to_ours(ours_to_blender(p)) - p).length() < 1e-15);
}

#[test]
fn bone_frames_are_orthonormal_with_y_along_the_bone() {
    for r in [cmu(), default_rig()] {
        for b in &r.skeleton.bones {
            let m = b.bone_to_world.rotation;
            assert!(orthonormality_error(&m) < 1e-12, "{}", b.name);
            assert!((m.determinant() - 1.0).abs() < 1e-12, "{}", b.name);
            let dir = (b.tail - b.head) / b.length;
            assert!((m.y_axis - dir).length() < 1e-12, "{}", b.name);
            assert_eq!(b.bone_to_world.translation, b.head);
            assert!(b.length > 1e-4 && b.length < 1.0, "{} {}", b.name, b.length);
        }
    }
}

#[test]
fn rest_pose_is_the_identity() {
    for r in [cmu(), default_rig()] {
        let n = r.skeleton.len();
        let posed = r.skeleton.pose(&Pose::rest(n)).unwrap();
        assert!(
            posed
                .skinning
                .iter()
                .all(|g| *g == RigidTransform::IDENTITY)
        );
        for (j, b) in r.skeleton.bones.iter().enumerate() {
            assert_eq!(posed.bone_to_world[j], b.bone_to_world);
            assert_eq!(posed.heads[j], b.head);
            assert!((posed.tails[j] - b.tail).length() < 1e-12);
        }
        for skinned in [
            lbs(&r.rest_body, &r.weights, &posed.skinning).unwrap(),
            dqs(&r.rest_body, &r.weights, &posed.skinning).unwrap(),
        ] {
            let max = skinned
                .iter()
                .zip(&r.rest_body)
                .map(|(a, b)| (*a - *b).length())
                .fold(0.0f32, f32::max);
            assert!(
                max < 1e-6,
                "{}: rest skinning moved a vertex by {max} m",
                r.rig.source
            );
        }
    }
}

#[test]
fn weights_are_normalised_over_the_body() {
    // Over the body only: at most 7 (cmu_mb) and 9 (default) influences (the
    // full mesh has 8 and 12); 39 default bones (tongue, eyes, …) weight no
    // body vertex.
    for (r, max_infl, no_weights) in [(cmu(), 7, 0), (default_rig(), 9, 39)] {
        let w = &r.weights;
        assert_eq!(w.vertex_count(), BODY_VERTICES);
        for i in 0..w.vertex_count() {
            let s: f64 = w.vertex(i).iter().map(|inf| inf.weight).sum();
            assert!((s - 1.0).abs() < 1e-12, "vertex {i}: Σw = {s}");
            let infl = w.vertex(i);
            assert!(infl.windows(2).all(|p| p[0].weight >= p[1].weight));
        }
        assert_eq!(w.stats.unweighted_vertices, 0);
        assert_eq!(w.stats.max_influences, max_infl);
        assert_eq!(w.stats.bones_without_weights, no_weights);
        assert!(w.stats.dropped_non_body_entries > 0);
        assert!(w.stats.max_sum_deviation < 1e-3);
        eprintln!("{}: {:?}", r.rig.source, w.stats);
    }
}

/// A seeded pose: every bone rotated by up to `max_angle` (rad) about a
/// random axis.
fn random_pose(n: usize, seed: u64, max_angle: f64) -> Pose {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut pose = Pose::rest(n);
    for q in &mut pose.local_rotations {
        let axis = DVec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        *q = DQuat::from_axis_angle(axis.normalize(), rng.random_range(-max_angle..max_angle));
    }
    pose.root_translation = DVec3::new(0.1, -0.05, 0.3);
    pose
}

#[test]
fn lbs_equals_dqs_for_single_bone_vertices() {
    for r in [cmu(), default_rig()] {
        let pose = random_pose(r.skeleton.len(), 7, 1.0);
        let g = r.skeleton.pose_transforms(&pose).unwrap();
        let a = lbs(&r.rest_body, &r.weights, &g).unwrap();
        let b = dqs(&r.rest_body, &r.weights, &g).unwrap();
        let mut single = 0;
        for i in 0..r.weights.vertex_count() {
            let infl = r.weights.vertex(i);
            if infl.len() == 1 {
                single += 1;
                let expect = g[infl[0].bone as usize].apply_point(r.rest_body[i]);
                assert!((a[i] - expect).length() < 2e-6, "{}", i);
                assert!((b[i] - expect).length() < 2e-6, "{}", i);
            }
        }
        assert!(
            single > 1000,
            "{}: only {single} single-bone vertices",
            r.rig.source
        );
        // Multi-bone vertices do differ (the comparison is not vacuous).
        let max_diff = a
            .iter()
            .zip(&b)
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0f32, f32::max);
        assert!(max_diff > 1e-3, "{max_diff}");
    }
}

fn angle(a: DVec3, b: DVec3) -> f64 {
    a.angle_between(b)
}

#[test]
fn elbow_bend_moves_the_hand_where_kinematics_says() {
    let r = cmu();
    let sk = &r.skeleton;
    let arm = sk.bone_index("LeftArm").unwrap();
    let fore = sk.bone_index("LeftForeArm").unwrap();
    let hand = sk.bone_index("LeftHand").unwrap();
    let elbow = sk.bones[fore].head;
    let wrist = sk.bones[hand].head;
    let upper = sk.bones[arm].tail - sk.bones[arm].head;
    let fore_dir = sk.bones[fore].tail - elbow;
    let b_fore = sk.bones[fore].bone_to_world.rotation;

    // 1. 90° about the forearm's local X axis.
    let mut pose = Pose::rest(sk.len());
    pose.local_rotations[fore] = DQuat::from_rotation_x(FRAC_PI_2);
    let posed = sk.pose(&pose).unwrap();
    let axis_world = b_fore * DVec3::X;
    let rot = glam::DMat3::from_axis_angle(axis_world, FRAC_PI_2);
    let expect_wrist = elbow + rot * (wrist - elbow);
    assert!((posed.heads[hand] - expect_wrist).length() < 1e-12);
    assert!(((posed.heads[hand] - elbow).length() - (wrist - elbow).length()).abs() < 1e-12);
    assert!(
        (posed.heads[hand] - wrist).length() > 0.1,
        "the hand must move"
    );
    let posed_fore = posed.tails[fore] - posed.heads[fore];
    assert!((angle(fore_dir, posed_fore) - FRAC_PI_2).abs() < 1e-9);
    assert!((posed_fore.length() - fore_dir.length()).abs() < 1e-12);
    // The upper arm and everything above it stay.
    assert_eq!(posed.heads[fore], elbow);
    assert_eq!(posed.skinning[arm], RigidTransform::IDENTITY);

    // 2. 90° about the elbow hinge u × f (a local axis of the forearm): the
    // upper-arm/forearm angle opens by exactly 90°.
    let hinge_world = upper.cross(fore_dir).normalize();
    let mut pose = Pose::rest(sk.len());
    pose.local_rotations[fore] =
        DQuat::from_axis_angle(b_fore.transpose() * hinge_world, FRAC_PI_2);
    let posed = sk.pose(&pose).unwrap();
    let before = angle(upper, fore_dir);
    let after = angle(upper, posed.tails[fore] - posed.heads[fore]);
    eprintln!(
        "elbow: upper/forearm angle {:.2}° → {:.2}°",
        before.to_degrees(),
        after.to_degrees()
    );
    assert!(
        (after - before - FRAC_PI_2).abs() < 1e-9,
        "{before} → {after}"
    );

    // 3. The skin follows: vertices bound only to the forearm and its
    // descendants (hand, fingers, thumb; all unrotated locally) move rigidly
    // with the forearm's motion.
    let g = &posed.skinning;
    let mut moving = vec![false; sk.len()];
    for (j, b) in sk.bones.iter().enumerate() {
        moving[j] = j == fore || b.parent.is_some_and(|p| moving[p]);
    }
    assert!(moving[hand] && !moving[arm]);
    assert_eq!(g[hand], g[fore]);
    let skinned = lbs(&r.rest_body, &r.weights, g).unwrap();
    let skinned_dq = dqs(&r.rest_body, &r.weights, g).unwrap();
    let mut checked = 0;
    for i in 0..r.weights.vertex_count() {
        let infl = r.weights.vertex(i);
        if infl.iter().all(|inf| moving[inf.bone as usize]) {
            let expect = rot_about(elbow, hinge_world, r.rest_body[i]);
            assert!((skinned[i] - expect).length() < 2e-6);
            assert!((skinned_dq[i] - expect).length() < 2e-6);
            checked += 1;
        }
    }
    assert!(checked > 200, "{checked}");
}

fn rot_about(pivot: DVec3, axis: DVec3, p: Vec3) -> Vec3 {
    let r = glam::DMat3::from_axis_angle(axis, FRAC_PI_2);
    (pivot + r * (p.as_dvec3() - pivot)).as_vec3()
}

#[test]
fn dqs_keeps_forearm_volume_better_than_lbs_under_twist() {
    let r = cmu();
    let sk = &r.skeleton;
    let fore = sk.bone_index("LeftForeArm").unwrap();
    let mut pose = Pose::rest(sk.len());
    pose.local_rotations[fore] = DQuat::from_rotation_y(FRAC_PI_2);
    let g = sk.pose_transforms(&pose).unwrap();
    let a = lbs(&r.rest_body, &r.weights, &g).unwrap();
    let b = dqs(&r.rest_body, &r.weights, &g).unwrap();
    // A twist about the bone's own axis leaves the axis in place.
    let head = sk.bones[fore].head;
    let axis = (sk.bones[fore].tail - head).normalize();
    let radius = |p: Vec3| {
        let d = p.as_dvec3() - head;
        (d - axis * d.dot(axis)).length()
    };
    // Vertices partly on the forearm (the blended zone at the elbow and
    // the wrist).
    let (mut rest, mut lin, mut dq, mut count) = (0.0, 0.0, 0.0, 0);
    for i in 0..r.weights.vertex_count() {
        let w = r.weights.weight(i, fore);
        if w > 0.2 && w < 0.8 {
            rest += radius(r.rest_body[i]);
            lin += radius(a[i]);
            dq += radius(b[i]);
            count += 1;
        }
    }
    let (lin_ratio, dq_ratio) = (lin / rest, dq / rest);
    eprintln!(
        "forearm twist 90°: {count} vertices, mean radius LBS ×{lin_ratio:.4}, DQS ×{dq_ratio:.4}"
    );
    assert!(count > 50, "{count}");
    assert!(lin_ratio < 0.95, "LBS should collapse: ×{lin_ratio}");
    assert!(dq_ratio > 0.98, "DQS should keep the radius: ×{dq_ratio}");
    assert!(dq_ratio - lin_ratio > 0.03);
}

/// The roll convention, checked against anatomy: elbows and knees are
/// hinges, and in both rigs (as in Blender rigs generally) they bend about
/// the bone's local X axis. With the roll applied with the wrong sign or
/// about the wrong axis, the 2.3 rad roll of the forearms would put local X
/// far off the hinge.
#[test]
fn elbow_and_knee_bend_about_local_x() {
    for (r, names) in [
        (
            cmu(),
            ["LeftForeArm", "RightForeArm", "LeftLeg", "RightLeg"],
        ),
        (
            default_rig(),
            [
                "lowerarm01.L",
                "lowerarm01.R",
                "lowerleg01.L",
                "lowerleg01.R",
            ],
        ),
    ] {
        for name in names {
            let sk = &r.skeleton;
            let b = &sk.bones[sk.bone_index(name).unwrap()];
            let p = &sk.bones[b.parent.unwrap()];
            let hinge = (p.tail - p.head).cross(b.tail - b.head).normalize();
            let x = b.bone_to_world.rotation.x_axis;
            assert!(
                hinge.dot(x).abs() > 0.95,
                "{name}: local X {x} vs hinge {hinge}"
            );
        }
    }
}

/// Oracle for the documented FK formula: `P_root = T·B_root·R_root`,
/// `P_j = P_parent · (B_parent⁻¹ · B_j) · R_j`, `G_j = P_j · B_j⁻¹`, evaluated
/// literally, against `Skeleton::pose` (which uses the equivalent form
/// `G_j = G_parent · B_j R_j B_j⁻¹`). Also: posed frames stay rigid and bone
/// lengths are kept.
#[test]
fn fk_matches_the_literal_formula_and_keeps_lengths() {
    for r in [cmu(), default_rig()] {
        let sk = &r.skeleton;
        let pose = random_pose(sk.len(), 11, 1.2);
        let posed = sk.pose(&pose).unwrap();
        let shift = RigidTransform::new(glam::DMat3::IDENTITY, pose.root_translation);
        let mut p_lit: Vec<RigidTransform> = Vec::new();
        for (j, b) in sk.bones.iter().enumerate() {
            let rot = RigidTransform::new(
                glam::DMat3::from_quat(pose.local_rotations[j].normalize()),
                DVec3::ZERO,
            );
            let p = match b.parent {
                None => shift.compose(&b.bone_to_world).compose(&rot),
                Some(par) => p_lit[par]
                    .compose(
                        &sk.bones[par]
                            .bone_to_world
                            .inverse()
                            .compose(&b.bone_to_world),
                    )
                    .compose(&rot),
            };
            p_lit.push(p);
            let g = p.compose(&b.bone_to_world.inverse());
            assert!(close(&g, &posed.skinning[j], 1e-12), "{}", b.name);
            assert!(close(&p, &posed.bone_to_world[j], 1e-12), "{}", b.name);
            let m = posed.bone_to_world[j].rotation;
            assert!(orthonormality_error(&m) < 1e-12);
            let len = (posed.tails[j] - posed.heads[j]).length();
            assert!((len - b.length).abs() < 1e-12, "{}", b.name);
            // The stored rest offset is B_parent⁻¹ · B_j.
            if let Some(par) = b.parent {
                let off = sk.bones[par]
                    .bone_to_world
                    .inverse()
                    .compose(&b.bone_to_world);
                assert!(close(&off, &sk.rest_bone_to_parent[j], 1e-15));
            }
        }
        // Heads of children whose rest head is the parent's tail stay there.
        for (j, b) in sk.bones.iter().enumerate() {
            if let Some(par) = b.parent
                && (b.head - sk.bones[par].tail).length() < 1e-9
            {
                assert!(
                    (posed.heads[j] - posed.tails[par]).length() < 1e-9,
                    "{}",
                    b.name
                );
            }
        }
    }
}

/// Max-abs-entry comparison of two rigid transforms (the rotation angle of
/// `a⁻¹b` is imprecise near 0: acos).
fn close(a: &RigidTransform, b: &RigidTransform, tol: f64) -> bool {
    a.to_rows()
        .iter()
        .flatten()
        .zip(b.to_rows().iter().flatten())
        .all(|(x, y)| (x - y).abs() <= tol)
}

/// Left and right bones are mirror images (x → −x in our world): the mirror
/// `S` maps the left frame's Y and Z axes onto the right's and its X axis
/// onto minus the right's (Blender mirrors bones with opposite roll).
#[test]
fn left_and_right_frames_are_mirror_images() {
    let s = |v: DVec3| DVec3::new(-v.x, v.y, v.z);
    for (r, left, right) in [(cmu(), "Left", "Right"), (default_rig(), ".L", ".R")] {
        let sk = &r.skeleton;
        let (mut pairs, mut shared) = (0, 0);
        for b in &sk.bones {
            let Some(other) = (if r.rig.source.contains("cmu_mb") {
                b.name
                    .strip_prefix(left)
                    .map(|rest| format!("{right}{rest}"))
            } else {
                b.name
                    .strip_suffix(left)
                    .map(|rest| format!("{rest}{right}"))
            }) else {
                continue;
            };
            let mi = sk.bone_index(&other).unwrap();
            let m = &sk.bones[mi];
            let (def_l, def_r) = (
                &r.rig.bones[sk.bone_index(&b.name).unwrap()],
                &r.rig.bones[mi],
            );
            // A joint both sides share (the tongue07 heads: one MEAN of two
            // vertices) lies on the midline only as well as the mesh is
            // symmetric (0.75 mm off for the tongue), which tilts these short
            // bones: skip such pairs.
            let off_midline = |same: bool, p: DVec3| same && p.x.abs() > 1e-5;
            if off_midline(def_l.head == def_r.head, b.head)
                || off_midline(def_l.tail == def_r.tail, b.tail)
            {
                shared += 1;
                continue;
            }
            assert!((s(b.head) - m.head).length() < 1e-5, "{} head", b.name);
            assert!((s(b.tail) - m.tail).length() < 1e-5, "{} tail", b.name);
            let (a, c) = (b.bone_to_world.rotation, m.bone_to_world.rotation);
            assert!((s(a.x_axis) + c.x_axis).length() < 1e-3, "{} x", b.name);
            assert!((s(a.y_axis) - c.y_axis).length() < 1e-3, "{} y", b.name);
            assert!((s(a.z_axis) - c.z_axis).length() < 1e-3, "{} z", b.name);
            pairs += 1;
        }
        assert!(pairs >= 10, "{}: {pairs} pairs", r.rig.source);
        assert!(shared <= 1, "{shared}");
        eprintln!(
            "{}: {pairs} mirrored pairs ({shared} skipped)",
            r.rig.source
        );
    }
}
