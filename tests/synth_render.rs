//! The z-buffer renderer against analytic ray casting, and the sensor models
//! against their formulas (DESIGN.md §4.3).

use glam::{DVec3, Vec3};
use scanbooth::calib::booth::booth6;
use scanbooth::calib::{AxialNoise, Camera, Disparity, ExtrinsicError, SensorModel};
use scanbooth::geom::{RigidTransform, TriMesh};
use scanbooth::synth::analytic::Shape;
use scanbooth::synth::raster::meshes::{icosphere, max_chord_deviation};
use scanbooth::synth::raster::{NO_TRIANGLE, SynthError, render_depth, render_rig};
use scanbooth::synth::sensor::{
    FLYING_EDGE_RELATIVE, apply_sensor, axial_sigma_m, perturb_rig, simulate_depth_m, simulate_rig,
};

const IDENTITY_ROWS: [[f64; 4]; 4] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// A camera at the world origin looking along +Z (camera frame = world frame).
fn camera(width: u32, height: u32, f: f64, cx: f64, cy: f64) -> Camera {
    Camera {
        id: 0,
        device: String::new(),
        serial: "TEST".into(),
        width,
        height,
        fx: f,
        fy: f,
        cx,
        cy,
        distortion: None,
        depth_scale: 1000.0,
        depth_min: 0.1,
        depth_max: 10.0,
        camera_to_world: IDENTITY_ROWS,
        sensor: SensorModel::default(),
    }
}

fn kinect_camera() -> Camera {
    camera(640, 480, 525.0, 319.5, 239.5)
}

/// A quad `center ± s·e1 ± s·e2` as two triangles.
fn quad(center: DVec3, e1: DVec3, e2: DVec3, s: f64) -> TriMesh {
    let p = |a: f64, b: f64| (center + e1 * (a * s) + e2 * (b * s)).as_vec3();
    TriMesh::new(
        vec![p(-1.0, -1.0), p(1.0, -1.0), p(1.0, 1.0), p(-1.0, 1.0)],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

/// The exact camera-frame depth of the ray of pixel (u, v) against `shape`.
fn exact_depth(camera: &Camera, shape: &Shape, u: u32, v: u32) -> Option<f64> {
    let camera_to_world = camera.camera_to_world().unwrap();
    let d_cam = DVec3::new(
        (f64::from(u) - camera.cx) / camera.fx,
        (f64::from(v) - camera.cy) / camera.fy,
        1.0,
    );
    shape.intersect(
        camera_to_world.translation,
        camera_to_world.rotation * d_cam,
    )
}

/// Pixels at the boundary of a coverage mask: covered with an uncovered
/// 4-neighbour or the other way round.
fn is_boundary(mask: &[bool], w: usize, h: usize, u: usize, v: usize) -> bool {
    let here = mask[v * w + u];
    let mut n = Vec::new();
    if u > 0 {
        n.push(mask[v * w + u - 1]);
    }
    if u + 1 < w {
        n.push(mask[v * w + u + 1]);
    }
    if v > 0 {
        n.push(mask[(v - 1) * w + u]);
    }
    if v + 1 < h {
        n.push(mask[(v + 1) * w + u]);
    }
    n.into_iter().any(|x| x != here)
}

#[test]
fn fronto_parallel_plane_renders_exactly_2000() {
    let cam = kinect_camera();
    let mesh = quad(DVec3::new(0.0, 0.0, 2.0), DVec3::X, DVec3::Y, 5.0);
    let view = render_depth(&mesh, &cam).unwrap();
    assert_eq!(view.covered_count(), 640 * 480);
    assert!(view.depth_m.iter().all(|&z| z == 2.0));
    assert!(view.triangle.iter().all(|&t| t == 0 || t == 1));
    let image = view.to_depth_image(&cam);
    assert!(image.data.iter().all(|&d| d == 2000));
    // Out of the camera's range: nothing stored.
    let mut near = cam.clone();
    near.depth_max = 1.5;
    assert_eq!(view.to_depth_image(&near).valid_count(), 0);
}

#[test]
fn shared_edges_are_watertight_with_the_top_left_rule() {
    // fx = 512, cx = 320, z = 2: screen coordinates of the vertices are exact
    // integers, so the square's edges and its diagonal run through pixel
    // centres. Top-left rule: columns 100..=199 and rows 50..=149 are covered
    // (left and top edges in, right and bottom out), each pixel exactly once.
    let cam = camera(640, 480, 512.0, 320.0, 240.0);
    let world = |u: f64, v: f64| {
        Vec3::new(
            ((u - 320.0) / 256.0) as f32,
            ((v - 240.0) / 256.0) as f32,
            2.0,
        )
    };
    let positions = vec![
        world(100.0, 50.0),
        world(200.0, 50.0),
        world(200.0, 150.0),
        world(100.0, 150.0),
    ];
    let both = TriMesh::new(positions.clone(), vec![[0, 1, 2], [0, 2, 3]]);
    let view = render_depth(&both, &cam).unwrap();
    assert_eq!(view.covered_count(), 100 * 100);
    for v in 0..480u32 {
        for u in 0..640u32 {
            let inside = (100..200).contains(&u) && (50..150).contains(&v);
            assert_eq!(
                view.depth_at(u, v).unwrap() > 0.0,
                inside,
                "pixel ({u}, {v})"
            );
        }
    }
    // Each triangle alone: the two counts add up (no pixel on the diagonal is
    // drawn twice or dropped), whichever winding.
    let first = render_depth(&TriMesh::new(positions.clone(), vec![[0, 1, 2]]), &cam).unwrap();
    let second = render_depth(&TriMesh::new(positions, vec![[0, 3, 2]]), &cam).unwrap();
    assert_eq!(first.covered_count() + second.covered_count(), 100 * 100);
    // The diagonal u − 100 = v − 50 belongs to exactly one of them.
    assert!(first.covered_count() == 5050 || second.covered_count() == 5050);
}

#[test]
fn tilted_plane_matches_ray_casting_within_0_1_mm() {
    // Camera 1 of the booth (high, tower 0) and a 1.6 m square tilted 50°
    // from facing it, centred on the booth axis.
    let cam = booth6(640, 480).cameras[1].clone();
    let camera_to_world = cam.camera_to_world().unwrap();
    let towards_camera = (camera_to_world.translation - DVec3::new(0.0, 1.2, 0.0)).normalize();
    let tilt = RigidTransform::from_axis_angle(DVec3::Y, 50f64.to_radians(), DVec3::ZERO);
    let normal = tilt.rotation * towards_camera;
    let e1 = normal.cross(DVec3::Y).normalize();
    let e2 = normal.cross(e1);
    let center = DVec3::new(0.0, 1.2, 0.0);
    let half = 0.8;
    let mesh = quad(center, e1, e2, half);
    let view = render_depth(&mesh, &cam).unwrap();
    let plane = Shape::Plane {
        point: center,
        normal,
    };
    let (w, h) = (640usize, 480usize);
    let mut analytic = vec![false; w * h];
    let mut exact = vec![0.0; w * h];
    for v in 0..h {
        for u in 0..w {
            if let Some(z) = exact_depth(&cam, &plane, u as u32, v as u32) {
                // Inside the square?
                let d_cam = DVec3::new(
                    (u as f64 - cam.cx) / cam.fx,
                    (v as f64 - cam.cy) / cam.fy,
                    1.0,
                );
                let hit = camera_to_world.translation + camera_to_world.rotation * d_cam * z;
                let q = hit - center;
                if q.dot(e1).abs() <= half && q.dot(e2).abs() <= half {
                    analytic[v * w + u] = true;
                    exact[v * w + u] = z;
                }
            }
        }
    }
    let covered = analytic.iter().filter(|&&c| c).count();
    assert!(
        covered > 20_000,
        "the square should fill a good part of the view: {covered}"
    );
    let mut max_err: f64 = 0.0;
    let mut mismatches = 0;
    for v in 0..h {
        for u in 0..w {
            let k = v * w + u;
            let rendered = view.depth_m[k];
            if (rendered > 0.0) != analytic[k] {
                mismatches += 1;
                assert!(
                    is_boundary(&analytic, w, h, u, v),
                    "coverage differs inside at ({u}, {v})"
                );
                continue;
            }
            if analytic[k] {
                max_err = max_err.max((f64::from(rendered) - exact[k]).abs());
            }
        }
    }
    eprintln!(
        "tilted plane: max depth error {max_err:e} m, {mismatches} silhouette mismatches of {covered}"
    );
    assert!(max_err < 1e-4, "max depth error {max_err} m");
    assert!(mismatches < 50, "{mismatches} silhouette pixels differ");
}

#[test]
fn icosphere_matches_the_sphere_within_its_tessellation_error() {
    let cam = booth6(640, 480).cameras[1].clone();
    let center = DVec3::new(0.0, 1.3, 0.0);
    let radius = 0.3;
    let mesh = icosphere(center.as_vec3(), radius as f32, 5);
    assert_eq!(mesh.triangles.len(), 20_480);
    let dev = max_chord_deviation(&mesh, radius);
    // Edge ≈ 1.05·r/32 ≈ 9.9 mm; gap ≈ e²/(6r) ≈ 0.05 mm, well under 0.5 mm.
    assert!(dev < 0.1e-3, "tessellation gap {dev} m");
    let view = render_depth(&mesh, &cam).unwrap();
    let sphere = Shape::Sphere { center, radius };
    let camera_to_world = cam.camera_to_world().unwrap();
    let (w, h) = (640usize, 480usize);
    let mut analytic = vec![false; w * h];
    let mut max_err: f64 = 0.0;
    let mut compared = 0;
    for v in 0..h {
        for u in 0..w {
            let Some(z) = exact_depth(&cam, &sphere, u as u32, v as u32) else {
                continue;
            };
            analytic[v * w + u] = true;
            let rendered = f64::from(view.depth_m[v * w + u]);
            if rendered == 0.0 {
                continue;
            }
            // Error along the ray ≈ gap / cos θ (θ between ray and normal):
            // compare where θ < 60°, bound 2·gap plus f32 rounding.
            let d_cam = DVec3::new(
                (u as f64 - cam.cx) / cam.fx,
                (v as f64 - cam.cy) / cam.fy,
                1.0,
            );
            let dir = camera_to_world.rotation * d_cam;
            let hit = camera_to_world.translation + dir * z;
            let cos = ((hit - center).normalize()).dot(-dir.normalize());
            if cos > 0.5 {
                compared += 1;
                let err = (rendered - z).abs();
                max_err = max_err.max(err);
                assert!(
                    err <= dev / cos + 1e-6,
                    "({u}, {v}): {err} m > {} m",
                    dev / cos
                );
            }
            // The faces lie inside the sphere: never in front of it.
            assert!(rendered >= z - 1e-6, "({u}, {v}) in front of the sphere");
        }
    }
    eprintln!("icosphere: gap {dev:e} m, max depth error {max_err:e} m over {compared} px");
    assert!(compared > 10_000, "{compared}");
    assert!(max_err < 0.5e-3, "{max_err}");
    // Coverage: the mesh is inside the sphere, so it covers a subset; the
    // sphere-only pixels sit on the silhouette.
    for v in 0..h {
        for u in 0..w {
            let k = v * w + u;
            let rendered = view.depth_m[k] > 0.0;
            if rendered {
                assert!(analytic[k], "mesh outside the sphere at ({u}, {v})");
            } else if analytic[k] {
                assert!(
                    is_boundary(&analytic, w, h, u, v),
                    "hole inside the silhouette at ({u}, {v})"
                );
            }
        }
    }
}

#[test]
fn triangle_behind_the_camera_does_not_render_and_crossing_ones_are_clipped() {
    let cam = kinect_camera();
    let behind = TriMesh::new(
        vec![
            Vec3::new(-3.0, -3.0, -1.0),
            Vec3::new(3.0, -3.0, -1.0),
            Vec3::new(0.0, 3.0, -1.0),
        ],
        vec![[0, 1, 2]],
    );
    assert_eq!(render_depth(&behind, &cam).unwrap().covered_count(), 0);
    // A floor-like triangle in the plane y = 0.5 (below the camera) from 2 m
    // behind it to 10 m in front: only the part in front renders, with the
    // exact depth z = 0.5 / ray_y.
    let crossing = TriMesh::new(
        vec![
            Vec3::new(-5.0, 0.5, -2.0),
            Vec3::new(5.0, 0.5, -2.0),
            Vec3::new(0.0, 0.5, 10.0),
        ],
        vec![[0, 1, 2]],
    );
    let view = render_depth(&crossing, &cam).unwrap();
    assert!(view.covered_count() > 10_000);
    for v in 0..480u32 {
        for u in 0..640u32 {
            let z = f64::from(view.depth_at(u, v).unwrap());
            if z == 0.0 {
                continue;
            }
            let ray_y = (f64::from(v) - cam.cy) / cam.fy;
            assert!(ray_y > 0.0, "pixel ({u}, {v}) above the horizon rendered");
            let exact = 0.5 / ray_y;
            assert!(
                (z - exact).abs() < 1e-6 * exact.max(1.0),
                "({u}, {v}): {z} vs {exact}"
            );
        }
    }
}

#[test]
fn nearest_surface_wins_and_rig_renders_every_camera() {
    let cam = kinect_camera();
    let mut mesh = quad(DVec3::new(0.0, 0.0, 3.0), DVec3::X, DVec3::Y, 5.0);
    let near = quad(DVec3::new(0.0, 0.0, 1.0), DVec3::X, DVec3::Y, 0.1);
    mesh.positions.extend_from_slice(&near.positions);
    mesh.triangles
        .extend(near.triangles.iter().map(|t| t.map(|i| i + 4)));
    let view = render_depth(&mesh, &cam).unwrap();
    assert_eq!(view.depth_at(320, 240), Some(1.0));
    assert!(view.triangle[240 * 640 + 320] >= 2);
    assert_eq!(view.depth_at(0, 0), Some(3.0));

    let rig = booth6(160, 120);
    let body = icosphere(Vec3::new(0.0, 1.0, 0.0), 0.3, 3);
    let views = render_rig(&body, &rig).unwrap();
    assert_eq!(views.len(), 6);
    for (view, camera) in views.iter().zip(&rig.cameras) {
        assert_eq!(view, &render_depth(&body, camera).unwrap());
        assert!(
            view.covered_count() > 100,
            "camera {} sees the sphere",
            camera.id
        );
        assert!(
            view.triangle
                .iter()
                .zip(&view.depth_m)
                .all(|(&t, &z)| (t == NO_TRIANGLE) == (z == 0.0))
        );
    }
}

#[test]
fn bad_camera_and_bad_mesh_are_errors() {
    let mut cam = kinect_camera();
    cam.camera_to_world[0][0] = 2.0;
    let mesh = quad(DVec3::new(0.0, 0.0, 2.0), DVec3::X, DVec3::Y, 1.0);
    let err = render_depth(&mesh, &cam).unwrap_err();
    assert!(
        matches!(err, SynthError::NotRigid { camera: 0, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("camera 0"), "{err}");
    let mut bad = mesh.clone();
    bad.triangles.push([0, 1, 9]);
    let err = render_depth(&bad, &kinect_camera()).unwrap_err();
    assert!(matches!(err, SynthError::Mesh(_)), "{err}");
    let mut cam = kinect_camera();
    cam.fx = 0.0;
    let err = render_depth(&mesh, &cam).unwrap_err();
    assert!(err.to_string().contains("fx"), "{err}");
}

// ---------------------------------------------------------------- sensor

fn plane_view(cam: &Camera, z: f64) -> (TriMesh, scanbooth::synth::raster::RenderedView) {
    let mesh = quad(DVec3::new(0.0, 0.0, z), DVec3::X, DVec3::Y, 10.0);
    let view = render_depth(&mesh, cam).unwrap();
    (mesh, view)
}

fn kinect_noise() -> AxialNoise {
    AxialNoise {
        a: 0.0012,
        b: 0.0019,
        z0: 0.4,
    }
}

#[test]
fn axial_noise_sigma_matches_the_model_at_three_depths() {
    let mut cam = kinect_camera();
    cam.sensor.axial_noise = kinect_noise();
    for z in [0.8, 1.5, 2.5] {
        let (mesh, view) = plane_view(&cam, z);
        let out = simulate_depth_m(&view, &mesh, &cam, 7).unwrap();
        let residuals: Vec<f64> = out.iter().map(|&m| f64::from(m) - z).collect();
        assert!(out.iter().all(|&m| m > 0.0));
        let n = residuals.len() as f64;
        let mean = residuals.iter().sum::<f64>() / n;
        let sd = (residuals
            .iter()
            .map(|r| (r - mean) * (r - mean))
            .sum::<f64>()
            / n)
            .sqrt();
        let expected = axial_sigma_m(&cam.sensor, z);
        eprintln!("z {z} m: σ measured {sd:e} m, model {expected:e} m");
        // The requirement is 10 %; with 307 200 samples the estimate is good
        // to ~0.3 %, so hold it to 3 %.
        assert!(
            (sd / expected - 1.0).abs() < 0.03,
            "z {z}: σ {sd} vs {expected}"
        );
        assert!(mean.abs() < expected * 0.02, "z {z}: bias {mean}");
    }
    assert!((axial_sigma_m(&cam.sensor, 2.5) - (0.0012 + 0.0019 * 2.1 * 2.1)).abs() < 1e-15);
}

#[test]
fn disparity_quantisation_puts_depths_on_the_disparity_grid() {
    let mut cam = kinect_camera();
    cam.sensor.axial_noise = kinect_noise();
    cam.sensor.disparity = Some(Disparity {
        baseline: 0.075,
        subpixel: 8.0,
    });
    let fb = cam.fx * 0.075;
    for z in [0.8, 2.5] {
        let (mesh, view) = plane_view(&cam, z);
        let out = simulate_depth_m(&view, &mesh, &cam, 3).unwrap();
        let mut levels = std::collections::BTreeSet::new();
        for &m in &out {
            let steps = fb / f64::from(m) * 8.0;
            assert!((steps - steps.round()).abs() < 1e-3, "z {m}: {steps} steps");
            levels.insert(steps.round() as i64);
        }
        // At 2.5 m one disparity step is z²/(f·B·8) ≈ 2 cm, so σ ≈ 10 mm
        // noise spreads over a handful of levels only.
        if z == 2.5 {
            assert!(levels.len() <= 8, "{} levels", levels.len());
        }
        assert!(levels.len() >= 2);
    }
}

#[test]
fn missing_fraction_is_measured_as_set() {
    let mut cam = kinect_camera();
    cam.sensor.missing_fraction = 0.1;
    let (mesh, view) = plane_view(&cam, 1.5);
    let image = apply_sensor(&view, &mesh, &cam, 11).unwrap();
    let missing = image.data.iter().filter(|&&d| d == 0).count() as f64 / image.data.len() as f64;
    // Binomial sd over 307 200 pixels ≈ 0.00054.
    assert!((missing - 0.1).abs() < 0.003, "{missing}");
    // The others are untouched.
    assert!(image.data.iter().all(|&d| d == 0 || d == 1500));
}

#[test]
fn grazing_dropout_at_80_degrees_and_none_at_30() {
    // A narrow view (64×48 px at f = 525: rays within ±3.5° of the axis).
    let mut cam = camera(64, 48, 525.0, 31.5, 23.5);
    cam.sensor.grazing_dropout_deg = 75.0;
    for (tilt_deg, expect_kept) in [(80.0, 0usize), (30.0, 64 * 48)] {
        let normal =
            RigidTransform::from_axis_angle(DVec3::Y, f64::to_radians(tilt_deg), DVec3::ZERO)
                .rotation
                * DVec3::NEG_Z;
        let e1 = normal.cross(DVec3::Y).normalize();
        let e2 = normal.cross(e1);
        let mesh = quad(DVec3::new(0.0, 0.0, 2.0), e1, e2, 20.0);
        let view = render_depth(&mesh, &cam).unwrap();
        assert_eq!(view.covered_count(), 64 * 48, "tilt {tilt_deg}");
        let image = apply_sensor(&view, &mesh, &cam, 1).unwrap();
        assert_eq!(image.valid_count(), expect_kept, "tilt {tilt_deg}");
    }
}

#[test]
fn flying_pixels_appear_only_next_to_depth_edges() {
    let mut cam = kinect_camera();
    cam.sensor.flying_pixel_prob = 0.5;
    let mut mesh = quad(DVec3::new(0.0, 0.0, 2.0), DVec3::X, DVec3::Y, 10.0);
    let near = quad(DVec3::new(0.0, 0.0, 1.0), DVec3::X, DVec3::Y, 0.2);
    mesh.positions.extend_from_slice(&near.positions);
    mesh.triangles
        .extend(near.triangles.iter().map(|t| t.map(|i| i + 4)));
    let view = render_depth(&mesh, &cam).unwrap();
    let out = simulate_depth_m(&view, &mesh, &cam, 5).unwrap();
    let (w, h) = (640usize, 480usize);
    let is_edge = |u: usize, v: usize| {
        let z = f64::from(view.depth_m[v * w + u]);
        let mut nb = vec![];
        if u > 0 {
            nb.push(v * w + u - 1);
        }
        if u + 1 < w {
            nb.push(v * w + u + 1);
        }
        if v > 0 {
            nb.push((v - 1) * w + u);
        }
        if v + 1 < h {
            nb.push((v + 1) * w + u);
        }
        nb.iter()
            .any(|&k| (f64::from(view.depth_m[k]) - z).abs() > FLYING_EDGE_RELATIVE * z)
    };
    let (mut edges, mut changed) = (0, 0);
    for v in 0..h {
        for u in 0..w {
            let k = v * w + u;
            let edge = is_edge(u, v);
            edges += usize::from(edge);
            if out[k] != view.depth_m[k] {
                changed += 1;
                assert!(edge, "pixel ({u}, {v}) changed away from an edge");
                // A blend of the two sides: between 1 m and 2 m.
                assert!((1.0..=2.0).contains(&out[k]), "{}", out[k]);
            }
        }
    }
    // The 0.4 m square at 1 m is ~210 px wide: ~4·210 edge pixels per side.
    assert!(edges > 1500 && edges < 1800, "{edges} edge pixels");
    let rate = changed as f64 / edges as f64;
    eprintln!("flying: {changed} of {edges} edge pixels changed");
    assert!((rate - 0.5).abs() < 0.06, "{changed} of {edges} changed");
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let rig = booth6(160, 120);
    let body = icosphere(Vec3::new(0.0, 1.0, 0.0), 0.3, 4);
    let a = simulate_rig(&body, &rig, 42).unwrap();
    let b = simulate_rig(&body, &rig, 42).unwrap();
    let c = simulate_rig(&body, &rig, 43).unwrap();
    assert_eq!(a, b);
    assert!(a.iter().all(|img| img.valid_count() > 300));
    for (x, y) in a.iter().zip(&c) {
        let differ = x.data.iter().zip(&y.data).filter(|(p, q)| p != q).count();
        assert!(
            differ > x.valid_count() / 4,
            "{differ} of {}",
            x.valid_count()
        );
    }
    // Two cameras with the same view but different ids get different noise.
    let cam = &rig.cameras[0];
    let view = render_depth(&body, cam).unwrap();
    let mut other = cam.clone();
    other.id = 9;
    assert_ne!(
        apply_sensor(&view, &body, cam, 42).unwrap(),
        apply_sensor(&view, &body, &other, 42).unwrap()
    );
}

#[test]
fn bad_sensor_parameters_and_mismatched_views_are_errors() {
    let mut cam = kinect_camera();
    let (mesh, view) = plane_view(&cam, 1.5);
    cam.sensor.missing_fraction = 1.5;
    let err = apply_sensor(&view, &mesh, &cam, 0).unwrap_err();
    assert!(
        err.to_string().contains("sensor.missing_fraction is 1.5"),
        "{err}"
    );
    let mut cam = kinect_camera();
    cam.sensor.axial_noise.a = -1.0;
    let err = apply_sensor(&view, &mesh, &cam, 0).unwrap_err();
    assert!(err.to_string().contains("axial_noise.a"), "{err}");
    let small = camera(320, 240, 262.5, 159.5, 119.5);
    let err = apply_sensor(&view, &mesh, &small, 0).unwrap_err();
    assert!(
        err.to_string().contains("640x480") && err.to_string().contains("320x240"),
        "{err}"
    );
    let other_mesh = TriMesh::new(mesh.positions.clone(), vec![[0, 1, 2]]);
    let err = apply_sensor(&view, &other_mesh, &kinect_camera(), 0).unwrap_err();
    assert!(
        matches!(
            err,
            SynthError::TriangleOutOfRange {
                triangle: 1,
                triangle_count: 1
            }
        ),
        "{err}"
    );
}

#[test]
fn perturbed_rig_errors_have_the_configured_scale() {
    let mut rig = booth6(160, 120);
    let error = ExtrinsicError {
        rotation_deg: 0.5,
        translation: 0.004,
    };
    for cam in rig.cameras.iter_mut().skip(1) {
        cam.sensor.extrinsic_error = Some(error);
    }
    let (mut angle_sq, mut shift_sq, mut n) = (0.0, 0.0, 0usize);
    for seed in 0..300 {
        let perturbed = perturb_rig(&rig, seed).unwrap();
        assert!(
            perturbed.validate().is_empty(),
            "seed {seed}: {:?}",
            perturbed.validate()
        );
        assert_eq!(
            perturbed.cameras[0], rig.cameras[0],
            "camera without error unchanged"
        );
        for (p, t) in perturbed.cameras.iter().zip(&rig.cameras).skip(1) {
            let (angle, shift) = t
                .camera_to_world()
                .unwrap()
                .difference(&p.camera_to_world().unwrap());
            angle_sq += angle * angle;
            shift_sq += shift * shift;
            n += 1;
            assert_eq!(p.sensor, t.sensor);
        }
    }
    let rms_angle_deg = (angle_sq / n as f64).sqrt().to_degrees();
    // Per axis: |Δt|² has mean 3σ².
    let rms_axis = (shift_sq / (3.0 * n as f64)).sqrt();
    assert!((rms_angle_deg / 0.5 - 1.0).abs() < 0.1, "{rms_angle_deg}°");
    assert!((rms_axis / 0.004 - 1.0).abs() < 0.1, "{rms_axis} m");
    assert_eq!(perturb_rig(&rig, 5).unwrap(), perturb_rig(&rig, 5).unwrap());
    assert_ne!(perturb_rig(&rig, 5).unwrap(), perturb_rig(&rig, 6).unwrap());
}

#[test]
fn lateral_jitter_moves_samples_across_edges_at_the_gaussian_rate() {
    // A 0.4 m square at 1 m before a wall at 2 m; jitter σ = 0.5 px. A pixel
    // just inside the square's left edge samples the wall when its rounded
    // horizontal offset is ≤ −1, i.e. δu < −0.5 px: P = 1 − Φ(1) = 0.1587
    // (the same on the four sides; vertical offsets along an edge change
    // nothing away from the corners).
    let mut cam = kinect_camera();
    cam.sensor.lateral_jitter_px = 0.5;
    let mut mesh = quad(DVec3::new(0.0, 0.0, 2.0), DVec3::X, DVec3::Y, 10.0);
    let near = quad(DVec3::new(0.0, 0.0, 1.0), DVec3::X, DVec3::Y, 0.2);
    mesh.positions.extend_from_slice(&near.positions);
    mesh.triangles
        .extend(near.triangles.iter().map(|t| t.map(|i| i + 4)));
    let view = render_depth(&mesh, &cam).unwrap();
    let out = simulate_depth_m(&view, &mesh, &cam, 9).unwrap();
    let w = 640usize;
    let near_px: Vec<usize> = (0..view.depth_m.len())
        .filter(|&k| view.depth_m[k] == 1.0)
        .collect();
    let (u0, u1) = (
        near_px.iter().map(|k| k % w).min().unwrap(),
        near_px.iter().map(|k| k % w).max().unwrap(),
    );
    let (v0, v1) = (
        near_px.iter().map(|k| k / w).min().unwrap(),
        near_px.iter().map(|k| k / w).max().unwrap(),
    );
    let (mut crossed, mut samples) = (0usize, 0usize);
    // Edge pixels of the square, corners excluded (2 px margin).
    for v in v0 + 2..=v1 - 2 {
        for u in [u0, u1] {
            samples += 1;
            crossed += usize::from(out[v * w + u] == 2.0);
        }
    }
    for u in u0 + 2..=u1 - 2 {
        for v in [v0, v1] {
            samples += 1;
            crossed += usize::from(out[v * w + u] == 2.0);
        }
    }
    let rate = crossed as f64 / samples as f64;
    assert!(
        (rate - 0.1587).abs() < 0.04,
        "{crossed} of {samples}: {rate}"
    );
    // Pixels 4 px (8σ) inside the square never see the wall, and no depth is
    // invented: every value is one of the two surfaces or missing.
    for v in v0 + 4..=v1 - 4 {
        for u in u0 + 4..=u1 - 4 {
            assert_eq!(out[v * w + u], 1.0, "({u}, {v})");
        }
    }
    assert!(out.iter().all(|&z| z == 0.0 || z == 1.0 || z == 2.0));
}

/// The simulated rig's per-frame sampler (`SensorView::frame_image`)
/// against the sessions' (`apply_sensor`) on a booth camera's full Kinect
/// model (jitter, grazing dropout, flying pixels, axial noise, disparity,
/// missing pixels): a wall at 1.5 m with a ball in front of it, eight draws
/// of each. The same share of pixels measured, the same mean depth, and —
/// what the quality gate's "standing still" reads — the same mean
/// |Δdepth| between two draws.
#[test]
fn frame_draws_have_the_statistics_of_session_draws() {
    use scanbooth::quality::still::trimmed_mean;
    use scanbooth::synth::sensor::SensorView;
    let rig = booth6(640, 480);
    let mut cam = rig.cameras[1].clone();
    cam.camera_to_world = IDENTITY_ROWS;
    let wall = quad(DVec3::new(0.0, 0.0, 1.5), DVec3::X, DVec3::Y, 2.0);
    let ball = icosphere(Vec3::new(-0.3, 0.0, 1.1), 0.2, 3);
    let offset = ball.positions.len() as u32;
    let mut scene = ball;
    scene.positions.extend(&wall.positions);
    scene
        .triangles
        .extend(wall.triangles.iter().map(|t| t.map(|i| i + offset)));
    let view = render_depth(&scene, &cam).unwrap();
    let prepared = SensorView::new(&view, &scene, &cam).unwrap();
    let session: Vec<_> = (0..8u64)
        .map(|seed| apply_sensor(&view, &scene, &cam, seed).unwrap())
        .collect();
    let frames: Vec<_> = (0..8u64).map(|k| prepared.frame_image(5, k)).collect();
    let summary = |images: &[scanbooth::io::depth_png::DepthImage]| {
        let n = images[0].data.len() as f64;
        let valid = images
            .iter()
            .map(|i| i.data.iter().filter(|&&d| d > 0).count() as f64 / n)
            .sum::<f64>()
            / images.len() as f64;
        // Mean stored depth on the wall's centre (the ball covers the left).
        let wall: Vec<f64> = images
            .iter()
            .flat_map(|i| {
                (100..380).flat_map(move |v| (480..620).map(move |u| i.data[v * 640 + u]))
            })
            .filter(|&d| d > 0)
            .map(f64::from)
            .collect();
        let mean_wall = wall.iter().sum::<f64>() / wall.len() as f64;
        // Trimmed mean |Δ| between consecutive draws, over pixels in both.
        let still = images
            .windows(2)
            .map(|w| {
                let mut d: Vec<f64> = w[0]
                    .data
                    .iter()
                    .zip(&w[1].data)
                    .filter(|(a, b)| **a > 0 && **b > 0)
                    .map(|(a, b)| (f64::from(*a) - f64::from(*b)).abs())
                    .collect();
                trimmed_mean(&mut d).unwrap()
            })
            .sum::<f64>()
            / (images.len() - 1) as f64;
        (valid, mean_wall, still)
    };
    let (v0, m0, s0) = summary(&session);
    let (v1, m1, s1) = summary(&frames);
    eprintln!(
        "session draws: {:.2} % measured, wall {m0:.2} mm, still {s0:.2} mm; \
         frame draws: {:.2} %, {m1:.2} mm, {s1:.2} mm",
        100.0 * v0,
        100.0 * v1
    );
    assert!((v0 - v1).abs() < 0.003, "measured {v0} vs {v1}");
    assert!((m0 - m1).abs() < 0.5, "wall depth {m0} vs {m1} mm");
    assert!((s0 / s1 - 1.0).abs() < 0.05, "still {s0} vs {s1} mm");
    assert!(s1 > 1.0, "two draws differ: {s1} mm");
}
