//! Depth processing (DESIGN.md §5, "Depth to points"): grid normals,
//! flying pixels, volume crop, floor RANSAC, voxel downsampling and the whole
//! per-camera chain on the demo session.

use glam::{DVec3, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanbooth::calib::booth::booth6;
use scanbooth::calib::{BoothVolume, Camera, SensorModel};
use scanbooth::depth::{
    ProcessOptions, VoxelGrid, VoxelKey, backproject, crop_to_volume, estimate_grid_normals,
    find_floor, process_view, remove_floor, remove_flying_pixels, remove_flying_pixels_with,
};
use scanbooth::geom::{KdTree, PointCloud};
use scanbooth::io::depth_png::DepthImage;
use scanbooth::synth::analytic::{Scene, Shape, render_depth};
use std::path::PathBuf;

fn angle_deg(a: DVec3, b: DVec3) -> f64 {
    a.normalize()
        .dot(b.normalize())
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// Camera 0 of the 320×240 booth with 0.05 mm depth steps, so that the
/// depth quantisation (±0.025 mm over a ≈ 11 mm central-difference baseline)
/// stays far below the angles asserted.
fn fine_camera() -> Camera {
    let mut cam = booth6(320, 240).cameras[0].clone();
    cam.depth_scale = 20000.0;
    cam.depth_max = 3.2;
    cam
}

/// Per-point world normals and positions of a rendered scene.
fn world_normals(cam: &Camera, scene: &Scene) -> (Vec<Vec3>, Vec<Vec3>, usize) {
    let image = render_depth(cam, scene).unwrap();
    let mut view = backproject(&image, cam).unwrap();
    let dropped = estimate_grid_normals(&mut view);
    // Every normal faces the camera in the camera frame.
    let normals = view.points_camera.normals.as_ref().unwrap();
    assert_eq!(normals.len(), view.len());
    for (n, p) in normals.iter().zip(&view.points_camera.positions) {
        assert!(n.dot(*p) < 0.0);
        assert!((n.length() - 1.0).abs() < 1e-5);
    }
    let world = view.to_world_for(cam).unwrap();
    (world.positions, world.normals.unwrap(), dropped)
}

#[test]
fn grid_normals_of_a_plane_are_within_one_degree() {
    let cam = fine_camera();
    let normal = DVec3::new(0.2, 0.1, 1.0).normalize();
    let scene = Scene {
        shapes: vec![Shape::Plane {
            point: DVec3::new(0.0, 0.8, 0.0),
            normal,
        }],
    };
    let (pos, nrm, dropped) = world_normals(&cam, &scene);
    assert_eq!(pos.len() + dropped, 320 * 240);
    assert_eq!(
        dropped, 0,
        "a plane filling the image has a normal everywhere"
    );
    let worst = nrm
        .iter()
        .map(|n| angle_deg(n.as_dvec3(), normal))
        .fold(0.0, f64::max);
    eprintln!("plane: worst normal error {worst:.4}°");
    assert!(worst < 1.0, "worst {worst}°");
}

#[test]
fn grid_normals_of_a_sphere_are_radial() {
    let cam = fine_camera();
    let center = DVec3::new(0.0, 0.6, 0.0);
    let scene = Scene {
        shapes: vec![Shape::Sphere {
            center,
            radius: 0.3,
        }],
    };
    let (pos, nrm, dropped) = world_normals(&cam, &scene);
    // Incidence of the viewing ray on the true surface (degrees).
    let eye = DVec3::new(
        cam.camera_to_world[0][3],
        cam.camera_to_world[1][3],
        cam.camera_to_world[2][3],
    );
    let frontal: Vec<f64> = pos
        .iter()
        .zip(&nrm)
        .filter(|(p, _)| angle_deg(p.as_dvec3() - center, eye - p.as_dvec3()) < 70.0)
        .map(|(p, n)| angle_deg(n.as_dvec3(), p.as_dvec3() - center))
        .collect();
    let frontal_worst = frontal.iter().copied().fold(0.0, f64::max);
    let mut err: Vec<f64> = pos
        .iter()
        .zip(&nrm)
        .map(|(p, n)| angle_deg(n.as_dvec3(), p.as_dvec3() - center))
        .collect();
    err.sort_by(f64::total_cmp);
    let p99 = err[err.len() * 99 / 100];
    let median = err[err.len() / 2];
    let worst = err[err.len() - 1];
    eprintln!(
        "sphere: {} points, {dropped} dropped, median {median:.3}°, p99 {p99:.3}°, max {worst:.3}°; {} points at < 70° incidence: max {frontal_worst:.3}°",
        pos.len(),
        frontal.len()
    );
    assert!(pos.len() > 5000 && frontal.len() * 10 > pos.len() * 7);
    // Away from the silhouette within 1°; at grazing incidence the
    // one-sided differences of the rim pixels reach some 17°.
    assert!(frontal_worst < 1.0, "{frontal_worst}");
    assert!(median < 0.5 && p99 < 8.0 && worst < 20.0);
}

/// A 40×30 px camera at the world origin looking along +Z.
/// A 40×30 depth image (mm) of a vertical step: columns 0-19 at `left`,
/// 20-39 at `right`.
fn step_image(left: u16, right: u16) -> DepthImage {
    DepthImage {
        width: 40,
        height: 30,
        data: (0..30 * 40)
            .map(|k| if k % 40 < 20 { left } else { right })
            .collect(),
    }
}

fn small_camera() -> Camera {
    Camera {
        id: 7,
        device: String::new(),
        serial: "TEST".into(),
        width: 40,
        height: 30,
        fx: 50.0,
        fy: 50.0,
        cx: 19.5,
        cy: 14.5,
        distortion: None,
        depth_scale: 1000.0,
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

/// `remove_flying_pixels_with(.., 2)`: a pixel needs two jumping
/// 4-neighbours to be flying, so the two columns of a clean step edge stay
/// (each has one jump, across the edge) while a mixed return between the two
/// sides (1.25 m at row 10 of the 1.0 / 1.5 m step) is dropped, with the two
/// pixels above and below it that now jump both across the edge and to it.
/// The default rule (1) drops both edge columns and the pixel right of the
/// mixed one: 61.
#[test]
fn flying_pixels_with_two_jumps_keep_a_clean_edge_and_drop_a_mixed_return() {
    let cam = small_camera();
    let mut image = step_image(1000, 1500);
    image.data[10 * 40 + 20] = 1250;
    let mut strict = backproject(&image, &cam).unwrap();
    assert_eq!(remove_flying_pixels(&mut strict, 0.03), 61);
    let mut view = backproject(&image, &cam).unwrap();
    assert_eq!(remove_flying_pixels_with(&mut view, 0.03, 2), 3);
    let kept: std::collections::HashSet<(u32, u32)> =
        (0..view.len()).map(|i| view.pixel(i).unwrap()).collect();
    for gone in [(20, 9), (20, 10), (20, 11)] {
        assert!(!kept.contains(&gone), "{gone:?} kept");
    }
    assert!(kept.contains(&(19, 10)) && kept.contains(&(21, 10)) && kept.contains(&(20, 12)));
    // 0 means 1.
    let mut zero = backproject(&image, &cam).unwrap();
    assert_eq!(remove_flying_pixels_with(&mut zero, 0.03, 0), 61);
}

#[test]
fn flying_pixels_are_exactly_the_step_edge() {
    let cam = small_camera();
    // Left half at 1.0 m, right half at 1.5 m: a 50 % jump between columns
    // 19 and 20; inside each half the depth is constant. One hole at (5, 5)
    // must not count as a jump.
    let mut image = step_image(1000, 1500);
    image.data[5 * 40 + 5] = 0;
    let mut view = backproject(&image, &cam).unwrap();
    assert_eq!(view.len(), 1199);
    let removed = remove_flying_pixels(&mut view, 0.03);
    assert_eq!(removed, 60);
    assert_eq!(view.len(), 1139);
    for i in 0..view.len() {
        let (u, _) = view.pixel(i).unwrap();
        assert!(u != 19 && u != 20, "edge pixel {u} kept");
    }
    assert_eq!(view.points_camera.camera_ids.as_ref().unwrap().len(), 1139);
    // A 2.9 % jump (1000 → 1029 mm) stays below the threshold.
    let image = step_image(1000, 1029);
    let mut view = backproject(&image, &cam).unwrap();
    assert_eq!(remove_flying_pixels(&mut view, 0.03), 0);
}

#[test]
fn volume_crop_keeps_inside_and_boundary_points() {
    let volume = BoothVolume {
        min: [-0.8, -0.05, -0.8],
        max: [0.8, 2.2, 0.8],
    };
    let mut cloud = PointCloud::from_positions(vec![
        Vec3::new(0.0, 1.0, 0.0),     // inside
        Vec3::new(0.79, 2.19, -0.79), // near the corner: inside
        Vec3::new(0.81, 1.0, 0.0),    // outside x
        Vec3::new(0.0, -0.06, 0.0),   // below
        Vec3::new(0.0, 1.0, -0.9),    // outside z
        Vec3::new(-0.5, 0.1, 0.5),    // inside
    ]);
    cloud.camera_ids = Some(vec![0, 1, 2, 3, 4, 5]);
    assert_eq!(crop_to_volume(&mut cloud, &volume), 3);
    assert_eq!(cloud.camera_ids, Some(vec![0, 1, 5]));
    assert_eq!(cloud.positions[2], Vec3::new(-0.5, 0.1, 0.5));
}

#[test]
fn floor_ransac_finds_the_floor_and_keeps_the_sphere() {
    let rig = booth6(320, 240);
    let cam = &rig.cameras[0];
    let (center, radius) = (DVec3::new(0.0, 0.3, 0.0), 0.3);
    let scene = Scene {
        shapes: vec![
            Shape::Plane {
                point: DVec3::ZERO,
                normal: DVec3::Y,
            },
            Shape::Sphere { center, radius },
        ],
    };
    let image = render_depth(cam, &scene).unwrap();
    let mut cloud = backproject(&image, cam).unwrap().to_world_for(cam).unwrap();
    let on_sphere = |p: Vec3| {
        let p = p.as_dvec3();
        ((p - center).length() - radius).abs() < p.y.abs()
    };
    let sphere_total = cloud.positions.iter().filter(|&&p| on_sphere(p)).count();
    let floor_total = cloud.len() - sphere_total;
    let tol = rig.floor.tolerance;
    let fit = find_floor(&cloud, &rig.floor, &Default::default()).unwrap();
    let tilt = fit.plane.tilt_deg();
    let height = fit.plane.height_at_origin();
    eprintln!(
        "floor: tilt {tilt:.4}°, height {:.4} mm, {} inliers of {} floor + {sphere_total} sphere points",
        height * 1e3,
        fit.inliers,
        floor_total
    );
    assert!(tilt < 0.5 && height.abs() < 0.001);
    // The sphere points inside the tolerance band: its bottom cap only.
    let cap: Vec<Vec3> = cloud
        .positions
        .iter()
        .copied()
        .filter(|&p| on_sphere(p) && fit.plane.distance(p.as_dvec3()).abs() <= tol)
        .collect();
    assert!(cap.iter().all(|p| p.y <= (tol + 0.001) as f32));
    eprintln!("sphere cap points in the floor band: {}", cap.len());
    assert!(
        cap.len() * 100 < sphere_total,
        "cap {} of {sphere_total}",
        cap.len()
    );
    assert_eq!(fit.inliers, floor_total + cap.len());
    let again = remove_floor(&mut cloud, &rig.floor, &Default::default()).unwrap();
    assert_eq!(again, fit, "seeded: the same plane again");
    assert_eq!(cloud.len(), sphere_total - cap.len());
    assert!(cloud.positions.iter().all(|&p| on_sphere(p)));
}

#[test]
fn voxel_downsampling_matches_brute_force_grouping() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let n = 3000;
    let positions: Vec<Vec3> = (0..n)
        .map(|_| {
            Vec3::new(
                rng.random_range(-0.3f32..0.3),
                rng.random_range(0.0f32..0.5),
                rng.random_range(-0.2f32..0.2),
            )
        })
        .collect();
    let normals: Vec<Vec3> = (0..n)
        .map(|_| Vec3::new(1.0, rng.random_range(-0.5f32..0.5), 0.0).normalize())
        .collect();
    let cams: Vec<u16> = (0..n).map(|_| rng.random_range(0u16..2)).collect();
    let size = 0.07;
    let mut cloud = PointCloud::from_positions(positions.clone());
    cloud.normals = Some(normals.clone());
    cloud.camera_ids = Some(cams.clone());
    let grid = VoxelGrid::new(size).unwrap();
    assert!(VoxelGrid::new(0.0).is_none() && VoxelGrid::new(f64::NAN).is_none());
    let out = grid.downsample(&cloud);

    // Brute force: a list of (key, sum, count), linear search per point.
    let mut groups: Vec<(VoxelKey, DVec3, DVec3, usize)> = Vec::new();
    for i in 0..n {
        let p = positions[i].as_dvec3();
        let key = (
            cams[i],
            [
                (p.x / size).floor() as i64,
                (p.y / size).floor() as i64,
                (p.z / size).floor() as i64,
            ],
        );
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => {
                g.1 += p;
                g.2 += normals[i].as_dvec3();
                g.3 += 1;
            }
            None => groups.push((key, p, normals[i].as_dvec3(), 1)),
        }
    }
    groups.sort_by_key(|g| g.0);
    assert_eq!(out.len(), groups.len());
    let out_normals = out.normals.as_ref().unwrap();
    let out_cams = out.camera_ids.as_ref().unwrap();
    for (k, g) in groups.iter().enumerate() {
        let c = g.1 / g.3 as f64;
        assert!((out.positions[k].as_dvec3() - c).abs().max_element() < 1e-6);
        assert!(angle_deg(out_normals[k].as_dvec3(), g.2) < 1e-3);
        assert_eq!(out_cams[k], g.0.0);
    }
    // Deterministic.
    assert_eq!(grid.downsample(&cloud), out);
}

#[test]
fn demo_session_views_lie_on_the_ground_truth_body() {
    use scanbooth::io::ply::read_ply;
    use scanbooth::io::session::Session;
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/demo");
    let session = Session::open(&dir).unwrap();
    let rig = session.manifest().rig.clone();
    let body = read_ply(&dir.join("ground_truth/body.ply")).unwrap();
    let tree = KdTree::build(&body.cloud.positions);
    let options = ProcessOptions::default();
    let mut all = PointCloud::default();
    for cam in &rig.cameras {
        let image = session.frame(0, cam.id).unwrap();
        let view = process_view(&image, cam, &rig.volume, &rig.floor, &options).unwrap();
        let s = view.stats;
        eprintln!("camera {}: {s:?}, floor {:?}", cam.id, view.floor);
        assert!(s.accounted());
        assert_eq!(s.kept, view.points_world.len());
        assert!(s.flying > 0 && s.floor > 0 && s.kept > 1000);
        let floor = view.floor.unwrap();
        assert!(floor.plane.tilt_deg() < 0.5 && floor.plane.height_at_origin().abs() < 0.003);
        all.append(&view.points_world);
    }
    // Distance to the ground-truth surface: the exact point-triangle
    // distance to every triangle around the 8 nearest vertices. That is the
    // distance to an actual piece of the surface, so it bounds the true
    // surface distance from above (the test can only be stricter than the
    // claim).
    let tris = &body.triangles;
    let verts = &body.cloud.positions;
    let mut around: Vec<Vec<usize>> = vec![Vec::new(); verts.len()];
    for (t, tri) in tris.iter().enumerate() {
        for &v in tri {
            around[v as usize].push(t);
        }
    }
    let d: Vec<f64> = all
        .positions
        .iter()
        .map(|&p| {
            tree.k_nearest(p, 8)
                .iter()
                .flat_map(|nb| around[nb.index].iter())
                .map(|&t| {
                    let [a, b, c] = tris[t].map(|i| verts[i as usize].as_dvec3());
                    (closest_on_triangle(p.as_dvec3(), a, b, c) - p.as_dvec3()).length()
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let mut ds = d.clone();
    ds.sort_by(f64::total_cmp);
    eprintln!(
        "surface distance quantiles 50/90/95/99 (mm): {:?}",
        [0.5, 0.9, 0.95, 0.99].map(|q| ds[(q * ds.len() as f64) as usize] * 1e3)
    );
    let within = d.iter().filter(|&&x| x <= 0.010).count();
    let frac = within as f64 / d.len() as f64;
    let low: Vec<Vec3> = all
        .positions
        .iter()
        .copied()
        .filter(|p| p.y < 0.005)
        .collect();
    eprintln!(
        "demo: {} points, {:.2} % within 10 mm of a ground-truth vertex, {} with y < 5 mm",
        d.len(),
        frac * 100.0,
        low.len()
    );
    assert!(frac >= 0.95, "{frac}");
    // No sole or foot point is left below 5 mm (the floor band took them):
    // what remains there is floor noise *below* the band, from the high
    // cameras (odd ids), which see the floor only as a strip ≈ 2.2 m away
    // where the Kinect disparity step (≈ 16 mm) exceeds the rig's 15 mm
    // tolerance. Found: 105 points (0.08 %), y from −26.6 to −14.8 mm.
    let ids = all.camera_ids.as_ref().unwrap();
    let low: Vec<(f32, u16, f64)> = all
        .positions
        .iter()
        .zip(ids)
        .zip(&d)
        .filter(|((p, _), _)| p.y < 0.005)
        .map(|((p, c), d)| (p.y, *c, *d))
        .collect();
    let lowest = low.iter().map(|l| l.0).fold(f32::INFINITY, f32::min);
    let highest = low.iter().map(|l| l.0).fold(f32::NEG_INFINITY, f32::max);
    eprintln!(
        "{} points below 5 mm, y from {:.1} to {:.1} mm",
        low.len(),
        lowest * 1e3,
        highest * 1e3
    );
    assert!(low.len() * 1000 < all.len());
    for (y, cam, dist) in low {
        assert!(
            cam % 2 == 1 && y < -0.014 && dist > 0.010,
            "{y} {cam} {dist}"
        );
    }
}

/// The closest point to `p` on triangle `abc` (Voronoi regions of the
/// vertices, edges and face).
fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

#[test]
fn closest_point_on_triangle_oracle() {
    let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
    for (p, want) in [
        (DVec3::new(0.2, 0.3, 0.5), DVec3::new(0.2, 0.3, 0.0)),
        (DVec3::new(-1.0, -1.0, 0.0), a),
        (DVec3::new(0.5, -2.0, 1.0), DVec3::new(0.5, 0.0, 0.0)),
        (DVec3::new(1.0, 1.0, 0.0), DVec3::new(0.5, 0.5, 0.0)),
        (DVec3::new(3.0, -0.5, 0.0), b),
    ] {
        let q = closest_on_triangle(p, a, b, c);
        assert!((q - want).length() < 1e-12, "{p} -> {q}, expected {want}");
    }
}

#[test]
fn process_view_rejects_bad_options_naming_the_field() {
    let rig = booth6(160, 120);
    let cam = &rig.cameras[0];
    let image = render_depth(cam, &Scene::person_proxy()).unwrap();
    for (options, field) in [
        (
            ProcessOptions {
                voxel_size: -0.01,
                ..Default::default()
            },
            "voxel_size",
        ),
        (
            ProcessOptions {
                max_relative_jump: f64::NAN,
                ..Default::default()
            },
            "max_relative_jump",
        ),
    ] {
        let err = process_view(&image, cam, &rig.volume, &rig.floor, &options).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("camera 0") && msg.contains(field), "{msg}");
    }
    // Without downsampling, floor removal or crop every back-projected point
    // is either a flying pixel, normal-less, or kept.
    let options = ProcessOptions {
        voxel_size: 0.0,
        floor: false,
        crop_to_volume: false,
        ..Default::default()
    };
    let view = process_view(&image, cam, &rig.volume, &rig.floor, &options).unwrap();
    let s = view.stats;
    assert!(s.accounted() && view.floor.is_none());
    assert_eq!((s.outside_volume, s.floor, s.kept), (0, 0, s.before_voxel));
    assert_eq!(
        s.kept + s.flying + s.no_normal,
        backproject(&image, cam).unwrap().len()
    );
}
