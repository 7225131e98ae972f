//! The SCAPE baseline encoding: exact round trips of the
//! template, a shaped person and an LBS-posed person; linearity; the part
//! rotation factored out; bad inputs; and the Poisson solve against a dense
//! pseudo-inverse oracle on tiny meshes.

mod common;

use common::SplitMix;
use glam::{DMat3, DQuat, DVec3, Vec3};
use nalgebra::DMatrix;
use scanbooth::body::assets::Assets;
use scanbooth::body::population::{PopulationOptions, make_person, population_detail_modifiers};
use scanbooth::body::pose::{PoseVariation, Poser, Skinning};
use scanbooth::body::shape::Shaper;
use scanbooth::body::skeleton::Skeleton;
use scanbooth::body::weights::SkinWeights;
use scanbooth::geom::TriMesh;
use scanbooth::model::scape::{
    FEATURES_PER_TRIANGLE, ScapeEncoder, ScapeError, centroid, part_rotations_from_skinning,
    triangle_parts,
};
use std::sync::OnceLock;

struct Fixture {
    shaper: Shaper,
    cmu: Poser,
    template: TriMesh,
    encoder: ScapeEncoder,
    details: Vec<String>,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let assets = Assets::locate().unwrap_or_else(|e| {
            panic!("MakeHuman assets missing ({e}): run fixtures/makehuman/fetch")
        });
        let shaper = Shaper::new(&assets).unwrap();
        let cmu = Poser::load(&assets, shaper.template(), "cmu_mb").unwrap();
        let template = shaper.template().base_body_mesh();
        let parts = triangle_parts(cmu.weights(), &template.triangles).unwrap();
        let encoder = ScapeEncoder::new(&template, parts).unwrap();
        let details = population_detail_modifiers(shaper.detail_names());
        Fixture {
            shaper,
            cmu,
            template,
            encoder,
            details,
        }
    })
}

/// Person `index` of a seeded population: the grounded full mesh (m).
fn shaped_full(index: usize) -> Vec<Vec3> {
    let f = fixture();
    let options = PopulationOptions {
        seed: 66,
        ..Default::default()
    };
    let person = make_person(&f.shaper, &options, index, &f.details).unwrap();
    let mut full = f.shaper.shape(&person.shape).unwrap();
    f.shaper.template().ground(&mut full).unwrap();
    full
}

/// (mean, max) per-vertex distance (mm).
fn errors_mm(a: &[Vec3], b: &[Vec3]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    let d: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(p, q)| (p.as_dvec3() - q.as_dvec3()).length() * 1e3)
        .collect();
    (
        d.iter().sum::<f64>() / d.len() as f64,
        d.iter().copied().fold(0.0, f64::max),
    )
}

fn identity_rotations(n: usize) -> Vec<DQuat> {
    vec![DQuat::IDENTITY; n]
}

fn round_trip(positions: &[Vec3], rotations: &[DQuat]) -> Vec<Vec3> {
    let e = &fixture().encoder;
    let s = e.encode(positions, rotations).unwrap();
    e.decode(&s, rotations, centroid(positions)).unwrap()
}

fn y_extent(p: &[Vec3]) -> f32 {
    let (lo, hi) = p
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v.y), hi.max(v.y))
        });
    hi - lo
}

#[test]
fn template_round_trip_is_exact() {
    let f = fixture();
    let e = &f.encoder;
    assert_eq!(e.vertex_count(), 13380);
    assert_eq!(e.feature_len(), 9 * f.template.triangles.len());
    assert_eq!(e.component_count(), 1, "the body skin is one component");
    assert_eq!(e.part_count(), f.cmu.weights().bone_count());
    let rot = identity_rotations(e.part_count());
    let s = e.encode(&f.template.positions, &rot).unwrap();
    // Every S_t of the template itself is the identity.
    let worst = s
        .chunks(FEATURES_PER_TRIANGLE)
        .map(|m| {
            let id = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
            m.iter()
                .zip(id)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "template S_t differs from I by {worst}");
    let back = e.decode(&s, &rot, centroid(&f.template.positions)).unwrap();
    let (mean, max) = errors_mm(&back, &f.template.positions);
    assert!(
        max <= 1e-3,
        "template round trip: mean {mean} mm, max {max} mm"
    );
}

#[test]
fn shaped_person_round_trip_is_exact() {
    let f = fixture();
    let full = shaped_full(3);
    let body = f.shaper.template().body_mesh(&full).unwrap();
    let rot = identity_rotations(f.encoder.part_count());
    let back = round_trip(&body.positions, &rot);
    let (mean, max) = errors_mm(&back, &body.positions);
    eprintln!("shaped person: mean {mean:.2e} mm, max {max:.2e} mm");
    assert!(max < 1e-3, "shaped person: mean {mean} mm, max {max} mm");
}

/// A person posed by the cmu_mb rig with LBS: (rest mesh, posed mesh,
/// skeleton, true part rotations).
fn lbs_posed(index: usize, pose_seed: u64) -> (TriMesh, TriMesh, Skeleton, Vec<DQuat>) {
    let f = fixture();
    let full = shaped_full(index);
    let template = f.shaper.template();
    let mut params = PoseVariation::default().sample(pose_seed);
    // A clearly posed body: arms well away from rest, elbows bent.
    params.arm_abduction = [30.0, -20.0];
    params.elbow_flexion = [40.0, 25.0];
    params.torso_twist = 10.0;
    let posed = f
        .cmu
        .pose_body(template, &full, &params, Skinning::Lbs)
        .unwrap();
    let rest = template.body_mesh(&full).unwrap();
    let rotations = part_rotations_from_skinning(&posed.posed.skinning);
    (rest, posed.mesh, posed.skeleton, rotations)
}

fn frobenius(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// Mean over triangles of ‖A_t − B_t‖_F.
fn mean_triangle_difference(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() / FEATURES_PER_TRIANGLE;
    a.chunks(FEATURES_PER_TRIANGLE)
        .zip(b.chunks(FEATURES_PER_TRIANGLE))
        .map(|(x, y)| frobenius(x, y))
        .sum::<f64>()
        / n as f64
}

#[test]
fn lbs_posed_person_round_trip_with_true_rotations_is_exact() {
    let f = fixture();
    let e = &f.encoder;
    let (rest, posed, _, rotations) = lbs_posed(5, 17);
    let back = round_trip(&posed.positions, &rotations);
    let (mean, max) = errors_mm(&back, &posed.positions);
    eprintln!("LBS-posed person: mean {mean:.2e} mm, max {max:.2e} mm");
    assert!(max < 1e-3, "posed person: mean {mean} mm, max {max} mm");

    // The part rotation is factored out: S of the posed body is close to S
    // of the same body at rest, while the raw gradients Q (encoded with
    // identity rotations) are far apart.
    let id = identity_rotations(e.part_count());
    let s_rest = e.encode(&rest.positions, &id).unwrap();
    let s_posed = e.encode(&posed.positions, &rotations).unwrap();
    let q_posed = e.encode(&posed.positions, &id).unwrap();
    let ds = mean_triangle_difference(&s_posed, &s_rest);
    let dq = mean_triangle_difference(&q_posed, &s_rest);
    eprintln!("mean ‖S_posed − S_rest‖_F = {ds:.4}, ‖Q_posed − Q_rest‖_F = {dq:.4}");
    assert!(ds < 0.2 * dq, "S difference {ds} vs Q difference {dq}");
}

#[test]
fn perturbed_part_rotations_make_the_error_grow() {
    let f = fixture();
    let e = &f.encoder;
    let (_, posed, skeleton, rotations) = lbs_posed(5, 17);
    let s = e.encode(&posed.positions, &rotations).unwrap();
    let anchor = centroid(&posed.positions);
    let exact = e.decode(&s, &rotations, anchor).unwrap();
    let (exact_mean, _) = errors_mm(&exact, &posed.positions);
    // One bone (the left forearm) turned by 10° more at decode.
    let forearm = skeleton.bone_index("LeftForeArm").unwrap();
    let mut one = rotations.clone();
    one[forearm] = DQuat::from_axis_angle(DVec3::Z, 10f64.to_radians()) * one[forearm];
    let (one_mean, one_max) = errors_mm(&e.decode(&s, &one, anchor).unwrap(), &posed.positions);
    // Every bone turned by a random 5° at decode.
    let mut rng = SplitMix(9);
    let all: Vec<DQuat> = rotations
        .iter()
        .map(|q| {
            let axis = DVec3::new(rng.f32() as f64, rng.f32() as f64, rng.f32() as f64);
            DQuat::from_axis_angle(axis.normalize(), 5f64.to_radians()) * *q
        })
        .collect();
    let (all_mean, all_max) = errors_mm(&e.decode(&s, &all, anchor).unwrap(), &posed.positions);
    // Identity rotations at decode: the pose is lost.
    let id = identity_rotations(e.part_count());
    let (id_mean, id_max) = errors_mm(&e.decode(&s, &id, anchor).unwrap(), &posed.positions);
    eprintln!(
        "decode error (mean/max mm): true {exact_mean:.1e}; forearm +10° {one_mean:.2}/{one_max:.1}; \
         all +5° {all_mean:.2}/{all_max:.1}; identity {id_mean:.2}/{id_max:.1}"
    );
    assert!(exact_mean < 1e-3);
    assert!(one_mean > 1.0 && one_max > 10.0, "{one_mean} {one_max}");
    assert!(all_mean > 10.0, "{all_mean}");
    assert!(id_mean > all_mean, "{id_mean} vs {all_mean}");
}

#[test]
fn averaged_features_of_two_people_decode_between_them() {
    let f = fixture();
    let e = &f.encoder;
    let id = identity_rotations(e.part_count());
    let template = f.shaper.template();
    let a = template.body_mesh(&shaped_full(0)).unwrap().positions;
    let b = template.body_mesh(&shaped_full(1)).unwrap().positions;
    let sa = e.encode(&a, &id).unwrap();
    let sb = e.encode(&b, &id).unwrap();
    let mid: Vec<f64> = sa.iter().zip(&sb).map(|(x, y)| 0.5 * (x + y)).collect();
    let anchor = 0.5 * (centroid(&a) + centroid(&b));
    let m = e.decode(&mid, &id, anchor).unwrap();
    assert!(m.iter().all(|p| p.is_finite()));
    let (ha, hb, hm) = (y_extent(&a), y_extent(&b), y_extent(&m));
    eprintln!("statures: {ha:.4} m, {hb:.4} m, decoded mean features {hm:.4} m");
    assert!(
        (ha - hb).abs() > 0.02,
        "pick two people of different stature"
    );
    assert!(
        hm > ha.min(hb) && hm < ha.max(hb),
        "{hm} not between {ha} and {hb}"
    );
    // The decode is linear in the features: the vertex-wise mean mesh.
    let avg: Vec<Vec3> = a.iter().zip(&b).map(|(p, q)| (*p + *q) * 0.5).collect();
    let (mean, max) = errors_mm(&m, &avg);
    eprintln!("decoded mean features vs mean mesh: mean {mean:.2e} mm, max {max:.2e} mm");
    assert!(max < 1e-3, "{mean} {max}");
}

/// A 4-triangle open fan around vertex 0 plus a fifth vertex, not planar.
fn tiny_mesh() -> TriMesh {
    let positions = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.10, 0.0, 0.01),
        Vec3::new(0.05, 0.09, -0.02),
        Vec3::new(-0.06, 0.07, 0.03),
        Vec3::new(-0.04, -0.08, 0.0),
        Vec3::new(0.12, 0.10, 0.05),
    ];
    let triangles = vec![[0, 1, 2], [0, 2, 3], [3, 4, 0], [1, 5, 2]];
    TriMesh::new(positions, triangles)
}

fn mat_entries(m: DMat3) -> [f64; 9] {
    let mut out = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            out[3 * r + c] = m.col(c)[r];
        }
    }
    out
}

fn from_entries(v: &[f64]) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(v[0], v[3], v[6]),
        DVec3::new(v[1], v[4], v[7]),
        DVec3::new(v[2], v[5], v[8]),
    )
}

#[test]
fn tiny_encode_maps_template_edges_onto_instance_edges() {
    let mesh = tiny_mesh();
    let e = ScapeEncoder::new(&mesh, vec![0, 1, 1, 0]).unwrap();
    let rot = [
        DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 0.7),
        DQuat::from_axis_angle(DVec3::Y, -0.4),
    ];
    let mut rng = SplitMix(4);
    let moved: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|p| *p * 1.3 + Vec3::new(rng.f32(), rng.f32(), rng.f32()) * 0.02)
        .collect();
    let s = e.encode(&moved, &rot).unwrap();
    // Oracle: R_p S_t e_k = f_k for both edges, and the normal goes to the
    // instance's scaled normal (Sumner-Popović).
    let d = |p: Vec3| p.as_dvec3();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let q = DMat3::from_quat(rot[[0, 1, 1, 0][t]]) * from_entries(&s[9 * t..9 * t + 9]);
        for k in 1..3 {
            let rest_edge = d(mesh.positions[tri[k] as usize]) - d(mesh.positions[tri[0] as usize]);
            let inst_edge = d(moved[tri[k] as usize]) - d(moved[tri[0] as usize]);
            let err = (q * rest_edge - inst_edge).length();
            assert!(err < 1e-12, "triangle {t} edge {k}: {err} m");
        }
        let n = |a: Vec3, b: Vec3, c: Vec3| {
            let x = (d(b) - d(a)).cross(d(c) - d(a));
            x / x.length().sqrt()
        };
        let [a, b, c] = tri.map(|i| i as usize);
        let err = (q * n(mesh.positions[a], mesh.positions[b], mesh.positions[c])
            - n(moved[a], moved[b], moved[c]))
        .length();
        assert!(err < 1e-12, "triangle {t} normal: {err}");
    }
}

#[test]
fn tiny_poisson_solve_matches_a_dense_pseudo_inverse() {
    let mesh = tiny_mesh();
    let parts = vec![0u16, 1, 1, 0];
    let e = ScapeEncoder::new(&mesh, parts.clone()).unwrap();
    let rot = [
        DQuat::from_axis_angle(DVec3::new(0.3, -1.0, 0.2).normalize(), 0.5),
        DQuat::from_axis_angle(DVec3::X, 1.1),
    ];
    // Inconsistent features (random S per triangle): the least-squares
    // problem has a non-zero residual.
    let mut rng = SplitMix(21);
    let features: Vec<f64> = (0..e.feature_len())
        .map(|i| f64::from(i % 4 == 0) + 0.4 * f64::from(rng.f32()))
        .collect();
    let anchor = DVec3::new(0.3, 1.2, -0.4);
    let got = e.decode(&features, &rot, anchor).unwrap();

    // Oracle: stack one row per (triangle, edge) of the incidence matrix D,
    // targets d_tk = R_p S_t e_tk; the minimum-norm least-squares solution
    // pinv(D)·d has zero centroid (the null space is the constants), so
    // adding the anchor gives the expected positions.
    let n = mesh.vertex_count();
    let rows = 2 * mesh.triangles.len();
    let mut dm = DMatrix::<f64>::zeros(rows, n);
    let mut targets = DMatrix::<f64>::zeros(rows, 3);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let q = DMat3::from_quat(rot[usize::from(parts[t])])
            * from_entries(&features[9 * t..9 * t + 9]);
        for k in 1..3 {
            let row = 2 * t + k - 1;
            dm[(row, tri[k] as usize)] = 1.0;
            dm[(row, tri[0] as usize)] = -1.0;
            let edge =
                (mesh.positions[tri[k] as usize] - mesh.positions[tri[0] as usize]).as_dvec3();
            let target = q * edge;
            for axis in 0..3 {
                targets[(row, axis)] = target[axis];
            }
        }
    }
    let pinv = dm.clone().pseudo_inverse(1e-12).unwrap();
    let y = &pinv * &targets;
    let residual = (&dm * &y - &targets).norm();
    assert!(
        residual > 1e-3,
        "the oracle case should be inconsistent ({residual})"
    );
    for i in 0..n {
        let expect = DVec3::new(y[(i, 0)], y[(i, 1)], y[(i, 2)]) + anchor;
        let err = (got[i].as_dvec3() - expect).length();
        assert!(err < 1e-6, "vertex {i}: {} vs {expect}, {err} m", got[i]);
    }
    // And consistent features (encoded from a mesh) decode to that mesh.
    let moved: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|p| Vec3::new(p.x * 1.2, p.z - 0.3 * p.y, p.y + 0.1 * p.x))
        .collect();
    let s = e.encode(&moved, &rot).unwrap();
    let back = e.decode(&s, &rot, centroid(&moved)).unwrap();
    let (_, max) = errors_mm(&back, &moved);
    assert!(max < 1e-4, "{max} mm");
    // Row-major layout: entry 9t + 3r + c is S_t[r][c].
    assert_eq!(
        mat_entries(from_entries(&s[0..9])).to_vec(),
        s[0..9].to_vec()
    );
}

#[test]
fn two_components_are_each_anchored() {
    // Two separate triangles: the relative offset is not in the features,
    // each component is decoded with its lowest vertex at the origin, then
    // the whole is shifted to the anchor centroid.
    let positions = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(5.0, 5.0, 5.0),
        Vec3::new(6.0, 5.0, 5.0),
        Vec3::new(5.0, 6.0, 5.0),
    ];
    let mesh = TriMesh::new(positions.clone(), vec![[0, 1, 2], [3, 4, 5]]);
    let e = ScapeEncoder::new(&mesh, vec![0, 0]).unwrap();
    assert_eq!(e.component_count(), 2);
    let rot = [DQuat::IDENTITY];
    let s = e.encode(&positions, &rot).unwrap();
    let back = e.decode(&s, &rot, DVec3::ZERO).unwrap();
    // Both triangles decoded on top of each other around the origin.
    for i in 0..3 {
        assert!((back[i] - back[i + 3]).length() < 1e-6);
    }
    assert!(centroid(&back).length() < 1e-6);
}

#[test]
fn triangle_parts_takes_the_heaviest_summed_bone() {
    // Vertex weights: v0 all bone 2, v1 60/40 bones 0/1, v2 all bone 1.
    let w = SkinWeights::from_lists(
        vec![vec![(2, 1.0)], vec![(0, 0.6), (1, 0.4)], vec![(1, 1.0)]],
        3,
    )
    .unwrap();
    // [0,1,2]: bone 0 0.6, bone 1 1.4, bone 2 1.0 → 1.
    // [0,0,1]: bone 2 2.0 → 2. [1,1,1]: bone 0 1.8 → 0.
    let parts = triangle_parts(&w, &[[0, 1, 2], [0, 0, 1], [1, 1, 1]]).unwrap();
    assert_eq!(parts, vec![1, 2, 0]);
    let err = triangle_parts(&w, &[[0, 1, 2], [0, 3, 1]])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("triangles[1]") && err.contains("vertex 3"),
        "{err}"
    );
}

fn message(r: Result<impl std::fmt::Debug, ScapeError>) -> String {
    r.unwrap_err().to_string()
}

#[test]
fn bad_inputs_are_errors_naming_the_field() {
    let mesh = tiny_mesh();
    let e = ScapeEncoder::new(&mesh, vec![0, 1, 1, 0]).unwrap();
    let rot = [DQuat::IDENTITY; 2];
    let p = mesh.positions.clone();

    let err = message(e.encode(&p[..5], &rot));
    assert!(
        err.contains("`mesh_positions`") && err.contains("5 vertices") && err.contains("6"),
        "{err}"
    );
    let mut nan = p.clone();
    nan[4].y = f32::NAN;
    let err = message(e.encode(&nan, &rot));
    assert!(
        err.contains("`mesh_positions[4]`") && err.contains("not finite"),
        "{err}"
    );
    let err = message(e.encode(&p, &rot[..1]));
    assert!(
        err.contains("`part_rotations`") && err.contains("at least 2"),
        "{err}"
    );
    let bad_rot = [DQuat::IDENTITY, DQuat::from_xyzw(0.0, f64::NAN, 0.0, 1.0)];
    let err = message(e.encode(&p, &bad_rot));
    assert!(err.contains("`part_rotations[1]`"), "{err}");
    let zero_rot = [DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0), DQuat::IDENTITY];
    let err = message(e.encode(&p, &zero_rot));
    assert!(err.contains("`part_rotations[0]`"), "{err}");

    let s = e.encode(&p, &rot).unwrap();
    let err = message(e.decode(&s[..35], &rot, DVec3::ZERO));
    assert!(
        err.contains("`features`") && err.contains("35") && err.contains("36"),
        "{err}"
    );
    let mut bad = s.clone();
    bad[13] = f64::INFINITY;
    let err = message(e.decode(&bad, &rot, DVec3::ZERO));
    assert!(
        err.contains("`features[13]`") && err.contains("triangle 1, entry 4"),
        "{err}"
    );
    let err = message(e.decode(&s, &rot, DVec3::new(0.0, f64::NAN, 0.0)));
    assert!(err.contains("`translation_anchor`"), "{err}");
    let err = message(e.decode(&s, &[], DVec3::ZERO));
    assert!(err.contains("`part_rotations`"), "{err}");

    let err = message(ScapeEncoder::new(&mesh, vec![0, 1]));
    assert!(
        err.contains("`triangle_part`") && err.contains("2 entries for 4 triangles"),
        "{err}"
    );
    let mut flat = mesh.clone();
    flat.positions[5] = flat.positions[1]; // triangle 3 = [1, 5, 2] collapses
    let err = message(ScapeEncoder::new(&flat, vec![0, 1, 1, 0]));
    assert!(
        err.contains("triangle 3") && err.contains("zero area"),
        "{err}"
    );
    let mut out_of_range = mesh.clone();
    out_of_range.triangles[2] = [3, 9, 0];
    let err = message(ScapeEncoder::new(&out_of_range, vec![0, 1, 1, 0]));
    assert!(err.contains("SCAPE template") && err.contains('9'), "{err}");
    assert_eq!(
        scanbooth::error::Classify::class(&ScapeError::Input {
            field: "x".into(),
            problem: "y".into()
        }),
        scanbooth::error::ErrorClass::BadInput
    );
}
