//! Instance skeletons and the vertex / global / local skeletal encodings
//! (`model::{instance, vertex, global, local}`) on the real MakeHuman
//! assets: frames against the rig's, round trips, canonical decodes, pose
//! invariance (paper §3.3, Fig. 6 right) and linearity.
//!
//! Needs `fixtures/makehuman/fetch` (or `$SCANBOOTH_MAKEHUMAN_DIR`); fails
//! loudly when the cache is missing. Figures: `cargo test --test encodings
//! -- --nocapture`.

use glam::{DQuat, DVec3, Vec3};
use scanbooth::body::assets::Assets;
use scanbooth::body::population::{Person, PopulationOptions, generate_population};
use scanbooth::body::pose::{PoseParams, PoseVariation, Poser, Skinning};
use scanbooth::body::regressor::{FitOptions, JointRegressor};
use scanbooth::body::skeleton::Skeleton;
use scanbooth::model::encoding::{
    Encoding, PoseTarget, weights_from_triplets, weights_to_triplets,
};
use scanbooth::model::global::{GlobalEncoding, Unpose};
use scanbooth::model::instance::SkeletonEmbedding;
use scanbooth::model::local::{LocalEncoding, OffsetFitOptions, OffsetRegressor, training_bodies};
use scanbooth::model::vertex::VertexEncoding;
use scanbooth::synth::people::PeopleGenerator;
use std::sync::OnceLock;
use std::time::Instant;

struct World {
    people: PeopleGenerator,
    poser: Poser,
    template_skeleton: Skeleton,
    template_body: Vec<Vec3>,
    embedding: SkeletonEmbedding,
    local: LocalEncoding,
    local_regressed: LocalEncoding,
    global: GlobalEncoding,
    global_exact: GlobalEncoding,
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let assets = Assets::locate()
            .expect("MakeHuman assets missing: run `fixtures/makehuman/fetch` first");
        let t0 = Instant::now();
        let people = PeopleGenerator::new(
            &assets,
            PopulationOptions {
                seed: 21,
                ..Default::default()
            },
        )
        .unwrap();
        let template = people.shaper().template();
        let poser = Poser::load(&assets, template, "cmu_mb").unwrap();
        let template_skeleton = poser.skeleton(template, template.full_positions()).unwrap();
        let template_body = template.base_body_mesh().positions;
        eprintln!("assets loaded in {:.1} s", t0.elapsed().as_secs_f64());
        let t1 = Instant::now();
        let regressor = JointRegressor::fit_with_weights(
            people.shaper(),
            poser.rig(),
            Some(poser.weights()),
            &FitOptions::default(),
        )
        .unwrap();
        eprintln!(
            "joint regressor fitted in {:.1} s",
            t1.elapsed().as_secs_f64()
        );
        // Roll calibration on 8 rest bodies of the training population.
        let calib = poser.rest_bodies(people.shaper(), 5, 8).unwrap();
        let calib_refs: Vec<(&[Vec3], &Skeleton)> =
            calib.iter().map(|(b, s)| (b.as_slice(), s)).collect();
        let embedding = SkeletonEmbedding::new(
            poser.rig(),
            regressor,
            poser.weights(),
            &template_skeleton,
            &template_body,
            &calib_refs,
        )
        .unwrap();
        let t2 = Instant::now();
        let training = training_bodies(people.shaper(), &poser, 30, 5).unwrap();
        let offsets = OffsetRegressor::fit(
            &embedding,
            poser.weights(),
            &template_body,
            &training,
            &OffsetFitOptions::default(),
        )
        .unwrap();
        eprintln!(
            "offset regressor fitted on {} meshes in {:.1} s",
            training.len(),
            t2.elapsed().as_secs_f64()
        );
        let local = LocalEncoding::new(embedding.clone(), poser.weights().clone(), None).unwrap();
        let local_regressed =
            LocalEncoding::new(embedding.clone(), poser.weights().clone(), Some(offsets)).unwrap();
        let global = GlobalEncoding::new(
            embedding.clone(),
            poser.weights().clone(),
            Unpose::BlendOfInverses,
        )
        .unwrap();
        let global_exact = GlobalEncoding::new(
            embedding.clone(),
            poser.weights().clone(),
            Unpose::InverseOfBlend,
        )
        .unwrap();
        World {
            people,
            poser,
            template_skeleton,
            template_body,
            embedding,
            local,
            local_regressed,
            global,
            global_exact,
        }
    })
}

/// Held-out people (population seed 21, not the regressors' 1 and 5).
fn person(index: usize) -> Person {
    let w = world();
    w.people
        .person(index, Some(PoseParams::default()))
        .unwrap()
        .person
}

/// A person's shaped full mesh (not grounded) and rest body vertices.
fn shaped(p: &Person) -> (Vec<Vec3>, Vec<Vec3>) {
    let w = world();
    let full = w.people.shaper().shape(&p.shape).unwrap();
    let body = w
        .people
        .shaper()
        .template()
        .body_mesh(&full)
        .unwrap()
        .positions;
    (full, body)
}

/// A clearly non-rest pose within the booth's range.
fn test_pose() -> PoseParams {
    PoseParams {
        arm_abduction: [18.0, -12.0],
        arm_flexion: [8.0, -6.0],
        elbow_flexion: [30.0, 15.0],
        hip_abduction: [6.0, 3.0],
        knee_flexion: [12.0, 4.0],
        torso_twist: 8.0,
        torso_tilt: -4.0,
        torso_lean: 5.0,
        head_twist: 10.0,
        head_tilt: 5.0,
        head_nod: -6.0,
        ..Default::default()
    }
}

fn per_vertex_mm(a: &[Vec3], b: &[Vec3]) -> Vec<f64> {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x.distance(*y)) * 1e3)
        .collect()
}

fn mean_max(e: &[f64]) -> (f64, f64) {
    (
        e.iter().sum::<f64>() / e.len() as f64,
        e.iter().copied().fold(0.0, f64::max),
    )
}

fn angle_deg(a: &glam::DMat3, b: &glam::DMat3) -> f64 {
    let r = a.transpose() * *b;
    let c = ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) * 0.5).clamp(-1.0, 1.0);
    c.acos().to_degrees()
}

fn quat_angle_deg(a: DQuat, b: DQuat) -> f64 {
    (2.0 * a.dot(b).abs().min(1.0).acos()).to_degrees()
}

fn stature(mesh: &[Vec3]) -> f32 {
    let (lo, hi) = mesh.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| {
        (lo.min(p.y), hi.max(p.y))
    });
    hi - lo
}

#[test]
fn instance_frames_at_rest_agree_with_the_rig_rest_frames() {
    let w = world();
    // On the template itself, X is the rig's by construction (up to the
    // regressed Y direction).
    let sk0 = w.embedding.embed(&w.template_body).unwrap();
    let on_template = w
        .template_skeleton
        .bones
        .iter()
        .zip(&sk0.bone_to_world)
        .map(|(b, f)| angle_deg(&b.bone_to_world.rotation, &f.rotation))
        .fold(0.0, f64::max);
    // Shaped, unposed people: the rig's frames (cube joints, Blender roll)
    // against the mesh-based frames.
    let mut all = Vec::new();
    let mut worst = (0.0, String::new());
    for i in 0..12 {
        let (full, body) = shaped(&person(i));
        let rig = w
            .poser
            .skeleton(w.people.shaper().template(), &full)
            .unwrap();
        let sk = w.embedding.embed(&body).unwrap();
        for (b, f) in rig.bones.iter().zip(&sk.bone_to_world) {
            let a = angle_deg(&b.bone_to_world.rotation, &f.rotation);
            if a > worst.0 {
                worst = (a, b.name.clone());
            }
            all.push(a);
        }
    }
    let (mean, max) = mean_max(&all);
    eprintln!(
        "rest frames vs rig: template max {on_template:.3}°; 12 people × 31 bones mean {mean:.3}°, max {max:.3}° ({})",
        worst.1
    );
    // The raw base mesh is outside the regressor's population (joints up
    // to 2 cm off the rig's): stated, not bounded. People: short bones
    // (toes 2 cm, hands 3 cm) carry the largest angles.
    assert!(on_template.is_finite());
    assert!(mean < 6.0 && max < 45.0, "mean {mean}°, max {max}°");
}

#[test]
fn instance_frames_follow_a_known_lbs_pose() {
    let w = world();
    let template = w.people.shaper().template();
    let (full, body) = shaped(&person(3));
    let params = test_pose();
    let posed = w
        .poser
        .pose_body(template, &full, &params, Skinning::Lbs)
        .unwrap();
    let pose = params.to_pose(&posed.skeleton).unwrap();
    let rest_sk = w.embedding.embed(&body).unwrap();
    let sk = w.embedding.embed(&posed.mesh.positions).unwrap();
    // Posed frames: the rig's FK frames against the mesh's own.
    let frame_err: Vec<f64> = posed
        .posed
        .bone_to_world
        .iter()
        .zip(&sk.bone_to_world)
        .map(|(r, f)| angle_deg(&r.rotation, &f.rotation))
        .collect();
    // Relative to the rest pose the rig's bias cancels: the change of frame
    // from rest to posed, per bone, against the rig's.
    let change_err: Vec<f64> = (0..w.embedding.bone_count())
        .map(|j| {
            let rig = posed.posed.bone_to_world[j].rotation
                * posed.skeleton.bones[j].bone_to_world.rotation.transpose();
            let ours = sk.bone_to_world[j].rotation * rest_sk.bone_to_world[j].rotation.transpose();
            angle_deg(&rig, &ours)
        })
        .collect();
    // Local rotations relative to the (instance) rest skeleton.
    let local = w.embedding.local_rotations_between(&rest_sk, &sk);
    let local_err: Vec<f64> = local
        .iter()
        .zip(&pose.local_rotations)
        .map(|(a, b)| quat_angle_deg(*a, *b))
        .collect();
    let names = w.embedding.bone_names.clone();
    let argmax = |e: &[f64]| {
        let (i, _) = e.iter().enumerate().fold(
            (0, 0.0),
            |acc, (i, &x)| if x > acc.1 { (i, x) } else { acc },
        );
        names[i].clone()
    };
    let (fm, fx) = mean_max(&frame_err);
    let (cm, cx) = mean_max(&change_err);
    let (lm, lx) = mean_max(&local_err);
    eprintln!(
        "LBS-posed frames vs rig FK: mean {fm:.3}°, max {fx:.3}° ({}); rest→posed change mean {cm:.3}°, max {cx:.3}° ({}); local rotations mean {lm:.3}°, max {lx:.3}° ({})",
        argmax(&frame_err),
        argmax(&change_err),
        argmax(&local_err)
    );
    // The posed frames carry the rest bias of the short bones (toes); the
    // rest → posed change and the local rotations do not.
    assert!(fm < 8.0 && fx < 45.0, "{fm} {fx}");
    assert!(cm < 0.6 && cx < 4.0, "{cm} {cx}");
    assert!(lm < 1.5 && lx < 7.0, "{lm} {lx}");
    // FK of the recovered pose and offsets rebuilds the frames exactly.
    let fk = w
        .embedding
        .forward(&w.embedding.offsets_of(&sk), &w.embedding.pose_of(&sk))
        .unwrap();
    for (a, b) in fk.iter().zip(&sk.bone_to_world) {
        let (ang, dist) = a.difference(b);
        assert!(ang < 1e-6 && dist < 1e-9, "{ang} {dist}");
    }
}

#[test]
fn vertex_round_trip_is_exact() {
    let w = world();
    let sp = w.people.person(1, None).unwrap();
    let enc = VertexEncoding {
        vertex_count: sp.mesh.positions.len(),
    };
    let e = enc.encode(&sp.mesh.positions).unwrap();
    assert_eq!(e.features.len(), enc.dim());
    assert_eq!(
        enc.decode(&e.features, PoseTarget::Canonical).unwrap(),
        sp.mesh.positions
    );
}

/// An LBS (cmu_mb) and a DQS (163-bone default, the ground truth) posed
/// mesh of the same person in [`test_pose`], and its rest body.
fn posed_pair(index: usize) -> (Vec<Vec3>, Vec<Vec3>, Vec<Vec3>) {
    let w = world();
    let template = w.people.shaper().template();
    let p = person(index);
    let (full, body) = shaped(&p);
    let lbs = w
        .poser
        .pose_body(template, &full, &test_pose(), Skinning::Lbs)
        .unwrap()
        .mesh
        .positions;
    let dqs = w.people.pose_person(p, test_pose()).unwrap().mesh.positions;
    (lbs, dqs, body)
}

#[test]
fn global_round_trip_in_the_inputs_own_pose() {
    let w = world();
    let (lbs, dqs, _) = posed_pair(4);
    let mut figures = Vec::new();
    for (enc, label) in [
        (&w.global, "paper Σ w A"),
        (&w.global_exact, "inverse of blend"),
    ] {
        for (mesh, input) in [(&lbs, "LBS cmu_mb"), (&dqs, "DQS default")] {
            let e = enc.encode(mesh).unwrap();
            assert_eq!(e.features.len(), enc.dim());
            let own = e.pose.as_ref().unwrap();
            let back = enc
                .decode(&e.features, PoseTarget::Frames(&own.bone_to_world))
                .unwrap();
            let (mean, max) = mean_max(&per_vertex_mm(&back, mesh));
            let via_pose = enc
                .decode(&e.features, PoseTarget::Pose(&own.pose))
                .unwrap();
            let (pmean, pmax) = mean_max(&per_vertex_mm(&via_pose, mesh));
            eprintln!(
                "global ({label}), {input}: own frames mean {mean:.3} / max {max:.2} mm; own local rotations mean {pmean:.3} / max {pmax:.2} mm"
            );
            figures.push((label, input, mean, max, pmean, pmax));
        }
    }
    // Measured, not ~0: the decode re-embeds the skeleton in the canonical
    // mesh, whose regressed joints differ from the encoder's (most at the
    // short bones); docs/model.md.
    for (label, _, mean, max, pmean, pmax) in figures {
        if label == "inverse of blend" {
            assert!(mean < 20.0 && max < 110.0, "{mean} {max}");
            assert!(pmean < 10.0 && pmax < 55.0, "{pmean} {pmax}");
        } else {
            assert!(mean < 2.5 && max < 50.0, "{mean} {max}");
            assert!(pmean < 2.5 && pmax < 50.0, "{pmean} {pmax}");
        }
    }
}

#[test]
fn local_round_trip_in_the_inputs_own_pose() {
    let w = world();
    let (lbs, dqs, _) = posed_pair(4);
    for (mesh, input) in [(&lbs, "LBS cmu_mb"), (&dqs, "DQS default")] {
        let e = w.local.encode(mesh).unwrap();
        assert_eq!(e.features.len(), w.local.dim());
        let own = e.pose.as_ref().unwrap();
        let back = w
            .local
            .decode(&e.features, PoseTarget::Frames(&own.bone_to_world))
            .unwrap();
        let (mean, max) = mean_max(&per_vertex_mm(&back, mesh));
        let via_pose = w
            .local
            .decode(&e.features, PoseTarget::Pose(&own.pose))
            .unwrap();
        let (pmean, pmax) = mean_max(&per_vertex_mm(&via_pose, mesh));
        eprintln!(
            "local, {input}: own frames mean {mean:.2e} / max {max:.2e} mm; own local rotations (carried offsets) mean {pmean:.3} / max {pmax:.2} mm"
        );
        assert!(max < 1e-3, "{max} mm");
        assert!(pmax < 1e-3, "{pmax} mm");
        // The same with bone offsets regressed from the bone vertices.
        let e = w.local_regressed.encode(mesh).unwrap();
        let own = e.pose.as_ref().unwrap();
        let via = w
            .local_regressed
            .decode(&e.features, PoseTarget::Pose(&own.pose))
            .unwrap();
        let (rmean, rmax) = mean_max(&per_vertex_mm(&via, mesh));
        eprintln!(
            "local with regressed offsets, {input}: own local rotations mean {rmean:.3} / max {rmax:.2} mm"
        );
        assert!(rmean < 15.0 && rmax < 25.0, "{rmean} {rmax}");
    }
}

#[test]
fn canonical_decode_of_an_lbs_posed_person_matches_the_rest_mesh() {
    let w = world();
    let (lbs, _, rest) = posed_pair(5);
    for (enc, label, mean_bound, max_bound) in [
        (&w.local as &dyn Encoding, "local", 0.5, 5.0),
        (&w.global, "global (paper Σ w A)", 0.5, 5.0),
        (&w.global_exact, "global (inverse of blend)", 0.5, 6.0),
    ] {
        let posed = enc
            .decode(&enc.encode(&lbs).unwrap().features, PoseTarget::Canonical)
            .unwrap();
        let unposed = enc
            .decode(&enc.encode(&rest).unwrap().features, PoseTarget::Canonical)
            .unwrap();
        let (mean, max) = mean_max(&per_vertex_mm(&posed, &unposed));
        eprintln!(
            "{label}: canonical of LBS-posed vs canonical of the rest mesh: mean {mean:.3} / max {max:.2} mm"
        );
        assert!(
            mean < mean_bound && max < max_bound,
            "{label}: {mean} {max}"
        );
    }
    // The rest mesh itself differs from canonical by the person's own bone
    // directions (canonical = the template's directions): stated, not a bound
    // of the encoding.
    let canon = w
        .local
        .decode(
            &w.local.encode(&rest).unwrap().features,
            PoseTarget::Canonical,
        )
        .unwrap();
    let root_shift = w.embedding.embed(&rest).unwrap().heads[0] - w.embedding.canonical_root_head;
    let shifted: Vec<Vec3> = canon.iter().map(|p| *p + root_shift.as_vec3()).collect();
    let (mean, max) = mean_max(&per_vertex_mm(&shifted, &rest));
    eprintln!(
        "rest mesh vs its canonical decode (root heads aligned): mean {mean:.2} / max {max:.2} mm"
    );
    assert!(mean < 70.0, "{mean}");
}

#[test]
fn pose_invariance_one_person_four_ground_truth_poses() {
    let w = world();
    let p = person(7);
    let poses = PoseVariation::default().sample_set(99, 4);
    let meshes: Vec<Vec<Vec3>> = poses
        .iter()
        .map(|q| w.people.pose_person(p.clone(), *q).unwrap().mesh.positions)
        .collect();
    let weights = w.poser.weights();
    let nbones = w.embedding.bone_count();
    for (enc, label, bound) in [
        // Goal < 1 mm (paper §3.3): reached, 0.94 mm.
        (&w.local as &dyn Encoding, "local", 1.0),
        (&w.global_exact, "global (inverse of blend)", 1.1),
    ] {
        let canon: Vec<Vec<Vec3>> = meshes
            .iter()
            .map(|m| {
                enc.decode(&enc.encode(m).unwrap().features, PoseTarget::Canonical)
                    .unwrap()
            })
            .collect();
        let mut per_vertex = vec![0.0; canon[0].len()];
        let mut pairs = 0;
        for a in 0..4 {
            for b in a + 1..4 {
                for (acc, d) in per_vertex
                    .iter_mut()
                    .zip(per_vertex_mm(&canon[a], &canon[b]))
                {
                    *acc += d;
                }
                pairs += 1;
            }
        }
        for d in &mut per_vertex {
            *d /= pairs as f64;
        }
        let (mean, max) = mean_max(&per_vertex);
        // Where the error sits: by the bone of largest weight.
        let mut sum = vec![0.0; nbones];
        let mut count = vec![0usize; nbones];
        for (i, d) in per_vertex.iter().enumerate() {
            let b = weights.vertex(i)[0].bone as usize;
            sum[b] += d;
            count[b] += 1;
        }
        let mut regions: Vec<(String, f64, f64)> = (0..nbones)
            .filter(|&b| count[b] > 0)
            .map(|b| {
                (
                    w.embedding.bone_names[b].clone(),
                    sum[b] / count[b] as f64,
                    sum[b] / per_vertex.iter().sum::<f64>() * 100.0,
                )
            })
            .collect();
        regions.sort_by(|a, b| b.1.total_cmp(&a.1));
        let top: Vec<String> = regions
            .iter()
            .take(6)
            .map(|(n, m, s)| format!("{n} {m:.2} mm ({s:.0} % of the total)"))
            .collect();
        let under_1mm = per_vertex.iter().filter(|&&d| d < 1.0).count() as f64
            / per_vertex.len() as f64
            * 100.0;
        eprintln!(
            "pose invariance ({label}, 4 DQS poses of the 163-bone rig, 6 pairs): mean {mean:.3} mm, max {max:.2} mm, {under_1mm:.0} % of vertices < 1 mm; worst regions: {}",
            top.join(", ")
        );
        assert!(mean < bound, "{label}: {mean} mm");
    }
}

#[test]
fn mean_of_two_encodings_decodes_between_the_two() {
    let w = world();
    // Two people of clearly different stature.
    let mut people: Vec<Person> = (0..8).map(person).collect();
    people.sort_by(|a, b| a.stature.total_cmp(&b.stature));
    let (short, tall) = (&people[0], &people[7]);
    let a = w.people.pose_person(short.clone(), test_pose()).unwrap();
    let b = w
        .people
        .pose_person(tall.clone(), PoseVariation::default().sample(3))
        .unwrap();
    for enc in [&w.local as &dyn Encoding, &w.global] {
        let fa = enc.encode(&a.mesh.positions).unwrap().features;
        let fb = enc.encode(&b.mesh.positions).unwrap().features;
        let mid: Vec<f64> = fa.iter().zip(&fb).map(|(x, y)| 0.5 * (x + y)).collect();
        let ma = enc.decode(&fa, PoseTarget::Canonical).unwrap();
        let mb = enc.decode(&fb, PoseTarget::Canonical).unwrap();
        let mm = enc.decode(&mid, PoseTarget::Canonical).unwrap();
        let (sa, sb, sm) = (stature(&ma), stature(&mb), stature(&mm));
        // The canonical decode is linear in the features (FK with fixed
        // rotations is linear in the offsets): the mean decodes to the mean.
        let avg: Vec<Vec3> = ma.iter().zip(&mb).map(|(x, y)| 0.5 * (*x + *y)).collect();
        let (_, dev) = mean_max(&per_vertex_mm(&mm, &avg));
        eprintln!(
            "{}: statures {sa:.3} / {sb:.3} m, mean encoding {sm:.3} m; max distance to the mean mesh {dev:.2e} mm",
            enc.name()
        );
        assert!(sa + 0.02 < sb, "{sa} {sb}");
        assert!(sm > sa && sm < sb, "{sa} {sm} {sb}");
        assert!((sm - 0.5 * (sa + sb)).abs() < 0.01, "{sm}");
        assert!(dev < 1e-2, "{dev} mm");
    }
}

#[test]
fn embedding_and_offsets_survive_serialisation() {
    let w = world();
    let json = serde_json::to_string(&w.embedding).unwrap();
    let back: SkeletonEmbedding = serde_json::from_str(&json).unwrap();
    back.validate("embedding.json").unwrap();
    let offsets_json =
        serde_json::to_string(w.local_regressed.offset_regressor().unwrap()).unwrap();
    let offsets: OffsetRegressor = serde_json::from_str(&offsets_json).unwrap();
    let triplets = weights_to_triplets(w.poser.weights());
    let weights = weights_from_triplets(
        &triplets,
        w.template_body.len(),
        w.embedding.bone_count(),
        "weights",
    )
    .unwrap();
    let local = LocalEncoding::new(back, weights, Some(offsets)).unwrap();
    let (_, dqs, _) = posed_pair(2);
    let f = w.local_regressed.encode(&dqs).unwrap().features;
    let a = w.local_regressed.decode(&f, PoseTarget::Canonical).unwrap();
    let b = local.decode(&f, PoseTarget::Canonical).unwrap();
    let (_, max) = mean_max(&per_vertex_mm(&a, &b));
    assert!(max < 1e-3, "{max} mm");
}

#[test]
fn bad_inputs_are_errors_that_name_what_is_wrong() {
    let w = world();
    let err = w
        .local
        .encode(&w.template_body[..10])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("body positions: expected 13380, found 10"),
        "{err}"
    );
    let err = w
        .global
        .decode(&[0.0; 3], PoseTarget::Canonical)
        .unwrap_err()
        .to_string();
    assert!(err.contains("features: expected 40140, found 3"), "{err}");
    let mut nan = w.template_body.clone();
    nan[17].y = f32::NAN;
    let err = w.local.encode(&nan).unwrap_err().to_string();
    assert!(
        err.contains("body positions") && err.contains("index 17"),
        "{err}"
    );
    let f = w.local.encode(&w.template_body).unwrap().features;
    let err = w
        .local
        .decode(&f, PoseTarget::Frames(&[]))
        .unwrap_err()
        .to_string();
    assert!(err.contains("target frames: expected 31, found 0"), "{err}");
    let mut bad = w.embedding.clone();
    bad.roll_refs[4].push((999_999, 0.1));
    let err = bad.validate("model.json").unwrap_err().to_string();
    assert!(
        err.contains("model.json") && err.contains("roll_refs[4]") && err.contains("999999"),
        "{err}"
    );
    let mut bad = w.embedding.clone();
    bad.parents[3] = Some(7);
    let err = bad.validate("model.json").unwrap_err().to_string();
    assert!(err.contains("parents[3]"), "{err}");
    let err = weights_from_triplets(&[(20_000, 0, 1.0)], 13380, 31, "model.json")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("weights[0]") && err.contains("vertex 20000"),
        "{err}"
    );
    let short = scanbooth::model::instance::InstancePose {
        local_rotations: vec![DQuat::IDENTITY; 2],
        root_head: DVec3::ZERO,
    };
    let err = w
        .local
        .decode(&f, PoseTarget::Pose(&short))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("pose local rotations: expected 31, found 2"),
        "{err}"
    );
}

#[test]
fn training_population_is_not_the_test_population() {
    // The regressors train on seeds 1 (joints) and 5 (offsets); the tests
    // use seed 21: no body is shared.
    let w = world();
    let train = generate_population(
        w.people.shaper(),
        &PopulationOptions {
            seed: 5,
            ..Default::default()
        },
        3,
    )
    .unwrap();
    let test: Vec<Person> = (0..3).map(person).collect();
    for t in &train {
        assert!(test.iter().all(|p| p.shape != t.shape));
    }
}
