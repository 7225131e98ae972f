//! Back-projection (DESIGN.md §5, "Depth to points"): conformance with
//! Open3D on real frames, distortion inversion, and synthetic spheres.

use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanbooth::calib::booth::booth6;
use scanbooth::calib::{Camera, Distortion, SensorModel};
use scanbooth::depth::{
    BackprojectOptions, DepthError, backproject, backproject_with, distort_normalized,
};
use scanbooth::io::depth_png::{DepthImage, read_depth_png};
use scanbooth::synth::analytic::{self, Scene, Shape};
use scanbooth::synth::raster::meshes::{icosphere, max_chord_deviation};
use scanbooth::synth::raster::render_depth;
use std::path::PathBuf;

/// The shared real-data folder (`../shared/realdata`, see its README).
fn realdata(file: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata");
    let path = dir.join(file);
    assert!(
        path.is_file(),
        "real test data {} is missing: the conformance tests need ../shared/realdata (see its README)",
        path.display()
    );
    path
}

/// Open3D's PrimeSense default camera (fx = fy = 525, cx = 319.5, cy = 239.5)
/// at the origin.
fn primesense(depth_scale: f64) -> Camera {
    Camera {
        id: 3,
        device: String::new(),
        serial: "PRIMESENSE".into(),
        width: 640,
        height: 480,
        fx: 525.0,
        fy: 525.0,
        cx: 319.5,
        cy: 239.5,
        distortion: None,
        depth_scale,
        depth_min: 0.4,
        depth_max: 4.0,
        camera_to_world: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
        sensor: SensorModel::default(),
    }
}

fn assert_matches_open3d(
    file: &str,
    depth_scale: f64,
    depth_trunc: f64,
    count: usize,
    centroid: [f64; 3],
) {
    let image = read_depth_png(&realdata(file)).unwrap();
    let camera = primesense(depth_scale);
    let view = backproject_with(&image, &camera, &BackprojectOptions::open3d(depth_trunc)).unwrap();
    assert_eq!(view.len(), count, "{file}: valid-pixel count");
    assert_eq!(
        view.len() + view.skipped_zero + view.skipped_range,
        640 * 480
    );
    let c = view.centroid_camera().unwrap();
    let err = (c - DVec3::from_array(centroid)).abs().max_element();
    eprintln!(
        "{file}: {} points, centroid differs from Open3D by {err:e} m",
        view.len()
    );
    assert!(
        err < 1e-6,
        "{file}: centroid {c} vs Open3D {centroid:?}: {err:e} m"
    );
    // Every point carries its pixel, and sits on that pixel's ray.
    for i in (0..view.len()).step_by(997) {
        let (u, v) = view.pixel(i).unwrap();
        let p = view.points_camera.positions[i].as_dvec3();
        let d = image.get(u, v).unwrap();
        assert!((p.z - f64::from(d) / depth_scale).abs() < 1e-6);
        assert!((p.x - (f64::from(u) - 319.5) * p.z / 525.0).abs() < 1e-6);
        assert!((p.y - (f64::from(v) - 239.5) * p.z / 525.0).abs() < 1e-6);
    }
}

// Reference values computed by Open3D 0.20.0 itself
// (`PointCloud.create_from_depth_image` with
// `PinholeCameraIntrinsicParameters.PrimeSenseDefault`), printed by
// tests/python/open3d_backproject_reference.py (pip install open3d; it also
// needs `apt-get install -y libusb-1.0-0`).

#[test]
fn person_depth_backprojects_as_open3d() {
    // depth_scale 1000, Open3D's default depth_trunc 3 m.
    assert_matches_open3d(
        "person-depth.png",
        1000.0,
        3.0,
        256_497,
        [
            -0.056_287_883_654_865_32,
            -0.031708795608191745,
            1.4399121523155807,
        ],
    );
}

#[test]
fn tum_depth_backprojects_as_open3d() {
    // depth_scale 5000, truncation beyond every valid depth (Open3D run with
    // depth_trunc = 1000 m; the largest raw value 46655 is 9.33 m).
    assert_matches_open3d(
        "tum-depth.png",
        5000.0,
        1000.0,
        248_250,
        [
            -0.003_646_684_425_060_798,
            -0.025822895826806958,
            2.477_112_824_015_507,
        ],
    );
}

#[test]
fn default_range_is_the_cameras_and_truncation_is_exclusive() {
    let image = read_depth_png(&realdata("person-depth.png")).unwrap();
    let mut camera = primesense(1000.0);
    camera.depth_min = 1.0;
    camera.depth_max = 2.0;
    let view = backproject(&image, &camera).unwrap();
    let inside = image
        .data
        .iter()
        .filter(|&&d| (1000..=2000).contains(&d))
        .count();
    assert_eq!(view.len(), inside);
    assert!(
        view.points_camera
            .positions
            .iter()
            .all(|p| (1.0..=2.0).contains(&p.z))
    );
    // Open3D drops z ≥ depth_trunc: pixels at exactly the truncation depth
    // (here the image's most frequent value) are dropped by `open3d(trunc)`
    // but kept by an inclusive range ending there.
    let mut histogram = vec![0usize; 65536];
    for &d in &image.data {
        histogram[d as usize] += 1;
    }
    let (mode, at_mode) = (1..65536)
        .map(|d| (d, histogram[d]))
        .max_by_key(|&(_, n)| n)
        .unwrap();
    assert!(at_mode > 100, "{at_mode} pixels at {mode}");
    let trunc = mode as f64 / 1000.0;
    let below = image
        .data
        .iter()
        .filter(|&&d| d > 0 && usize::from(d) < mode)
        .count();
    let o3d = backproject_with(&image, &camera, &BackprojectOptions::open3d(trunc)).unwrap();
    assert_eq!(o3d.len(), below);
    let inclusive =
        backproject_with(&image, &camera, &BackprojectOptions::with_range(0.0, trunc)).unwrap();
    assert_eq!(inclusive.len(), below + at_mode);
    // Pixel ids and camera ids carried along; to_world with the identity.
    assert_eq!(view.points_camera.camera_ids.as_ref().unwrap()[0], 3);
    assert_eq!(
        view.to_world_for(&camera).unwrap().positions,
        view.points_camera.positions
    );
}

#[test]
fn size_mismatch_and_bad_depth_scale_are_errors() {
    let camera = primesense(1000.0);
    let image = DepthImage::new(320, 240);
    let err = backproject(&image, &camera).unwrap_err();
    assert!(matches!(err, DepthError::SizeMismatch { .. }));
    let text = err.to_string();
    assert!(
        text.contains("320x240") && text.contains("640x480") && text.contains("camera 3"),
        "{text}"
    );
    let image = DepthImage::new(640, 480);
    for bad in [0.0, -1000.0, f64::NAN, f64::INFINITY] {
        let mut c = camera.clone();
        c.depth_scale = bad;
        let err = backproject(&image, &c).unwrap_err();
        assert!(err.to_string().contains("depth_scale"), "{err}");
    }
    let mut c = camera.clone();
    c.camera_to_world[1][1] = 0.5;
    let view = backproject(&image, &c).unwrap();
    assert!(matches!(
        view.to_world_for(&c),
        Err(DepthError::NotRigid { camera: 3, .. })
    ));
}

#[test]
fn distorted_projection_is_inverted_to_1e_6_m() {
    // Known 3D points are projected with distortion; the principal point is
    // shifted per point so the projection lands exactly on a pixel centre,
    // the point's depth is stored there, and back-projection must return it.
    let distortion = Distortion {
        k1: 0.21,
        k2: -0.52,
        p1: 0.0012,
        p2: -0.0009,
        k3: 0.35,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let mut worst: f64 = 0.0;
    for _ in 0..60 {
        let z_raw: u16 = rng.random_range(500..4000);
        let z = f64::from(z_raw) / 1000.0;
        let x_n: f64 = rng.random_range(-0.55..0.55);
        let y_n: f64 = rng.random_range(-0.42..0.42);
        let known = DVec3::new(x_n * z, y_n * z, z);
        let mut camera = primesense(1000.0);
        camera.distortion = Some(distortion);
        let (xd, yd) = distort_normalized(&distortion, known.x / known.z, known.y / known.z);
        let (u, v) = (camera.fx * xd + camera.cx, camera.fy * yd + camera.cy);
        let (pu, pv) = (u.round(), v.round());
        assert!(
            (0.0..640.0).contains(&pu) && (0.0..480.0).contains(&pv),
            "{u} {v}"
        );
        camera.cx += pu - u;
        camera.cy += pv - v;
        let mut image = DepthImage::new(640, 480);
        image.data[pv as usize * 640 + pu as usize] = z_raw;
        let view = backproject(&image, &camera).unwrap();
        assert_eq!(view.len(), 1);
        assert_eq!(view.pixel(0), Some((pu as u32, pv as u32)));
        let got = view.points_camera.positions[0].as_dvec3();
        // f32 storage of a ≤ 4 m coordinate rounds by ≤ 2.4e-7 m.
        let err = (got - known).length();
        worst = worst.max(err);
        assert!(err < 1e-6, "{known} → {got}: {err:e} m");
    }
    eprintln!("distortion round trip: worst {worst:e} m");
    // Without the distortion model the same pixels land elsewhere: the test
    // exercises the inversion.
    let (xd, _) = distort_normalized(&distortion, 0.5, 0.4);
    assert!((xd - 0.5).abs() > 0.01);
}

/// Distance of each back-projected world point from the sphere, against the
/// per-point quantisation bound `0.5/depth_scale · |ray|` plus `extra`.
fn assert_on_sphere(
    image: &DepthImage,
    camera: &Camera,
    center: DVec3,
    radius: f64,
    extra: f64,
) -> usize {
    let view = backproject(image, camera).unwrap();
    let world = view.to_world_for(camera).unwrap();
    let mut worst: f64 = 0.0;
    for (i, p) in world.positions.iter().enumerate() {
        let (u, v) = view.pixel(i).unwrap();
        let ray = DVec3::new(
            (f64::from(u) - camera.cx) / camera.fx,
            (f64::from(v) - camera.cy) / camera.fy,
            1.0,
        );
        let bound = 0.5 / camera.depth_scale * ray.length() + extra + 1e-6;
        let dist = ((p.as_dvec3() - center).length() - radius).abs();
        worst = worst.max(dist);
        assert!(
            dist <= bound,
            "pixel ({u}, {v}): {dist:e} m off the sphere > {bound:e}"
        );
    }
    eprintln!("sphere: {} points, worst {worst:e} m", world.len());
    assert!(worst < 0.55e-3);
    world.len()
}

#[test]
fn analytic_and_rasterized_spheres_backproject_onto_the_sphere() {
    let rig = booth6(640, 480);
    let camera = &rig.cameras[1];
    let center = DVec3::new(0.0, 1.3, 0.0);
    let radius = 0.3;
    let scene = Scene {
        shapes: vec![Shape::Sphere { center, radius }],
    };
    let exact = analytic::render_depth(camera, &scene).unwrap();
    let n_exact = assert_on_sphere(&exact, camera, center, radius, 0.0);
    assert!(n_exact > 30_000);

    let mesh = icosphere(center.as_vec3(), radius as f32, 6);
    let gap = max_chord_deviation(&mesh, radius);
    assert!(gap < 30e-6, "{gap}");
    let rendered = render_depth(&mesh, camera).unwrap().to_depth_image(camera);
    let n_mesh = assert_on_sphere(&rendered, camera, center, radius, gap);
    // Same silhouette up to its boundary pixels.
    assert!(n_mesh.abs_diff(n_exact) < 600, "{n_mesh} vs {n_exact}");
}

#[test]
fn simulated_booth_views_of_a_sphere_merge_onto_the_sphere() {
    // Six 320×240 Kinect-model views of a sphere on the booth axis, each
    // back-projected and taken to the world with its camera: the merged cloud
    // lies on the sphere within the sensor noise (σ ≈ 3-4 mm at 1.2-1.5 m,
    // plus disparity steps of ~5 mm), apart from a few flying pixels.
    use scanbooth::synth::sensor::simulate_rig;
    let rig = booth6(320, 240);
    let center = DVec3::new(0.0, 1.1, 0.0);
    let radius = 0.3;
    let mesh = icosphere(center.as_vec3(), radius as f32, 5);
    let images = simulate_rig(&mesh, &rig, 77).unwrap();
    let mut dists = Vec::new();
    for (image, camera) in images.iter().zip(&rig.cameras) {
        let world = backproject(image, camera)
            .unwrap()
            .to_world_for(camera)
            .unwrap();
        assert!(
            world.len() > 2_000,
            "camera {}: {} points",
            camera.id,
            world.len()
        );
        assert!(
            world
                .camera_ids
                .as_ref()
                .unwrap()
                .iter()
                .all(|&id| id == camera.id)
        );
        dists.extend(
            world
                .positions
                .iter()
                .map(|p| ((p.as_dvec3() - center).length() - radius).abs()),
        );
    }
    dists.sort_by(f64::total_cmp);
    let median = dists[dists.len() / 2];
    let p95 = dists[dists.len() * 95 / 100];
    eprintln!(
        "booth sphere: {} points, median {median:e} m, p95 {p95:e} m",
        dists.len()
    );
    assert!(median < 4e-3, "{median}");
    assert!(p95 < 12e-3, "{p95}");
}
