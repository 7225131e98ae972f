//! The preview rasterizer: silhouettes of known shapes have their analytic
//! area, the back view mirrors the front, scan points get the colour of
//! their distance (and hide behind the surface), the font draws distinct
//! digits, the PNG round trips; the accelerated distance matches the
//! brute-force oracle.

mod common;

use common::SplitMix;
use glam::Vec3;
use image::{Rgb, RgbImage};
use scanbooth::geom::{PointCloud, TriMesh};
use scanbooth::render::distance::{SurfaceDistance, brute_force_distance};
use scanbooth::render::font::{GLYPH_HEIGHT, GLYPH_WIDTH, draw_text, ink, text_width};
use scanbooth::render::preview::{LABEL_BAND, PreviewLayout, preview_layout};
use scanbooth::render::ramp::ramp_color;
use scanbooth::render::{PreviewOptions, render_preview, write_preview_png};
use scanbooth::synth::raster::meshes::{capsule, icosphere};

/// An axis-aligned box from `lo` to `hi` (12 triangles, outward).
fn cuboid(lo: Vec3, hi: Vec3) -> TriMesh {
    let p = |i: u32| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    };
    let positions = (0..8).map(p).collect();
    let quads = [
        [0, 2, 3, 1], // -z
        [4, 5, 7, 6], // +z
        [0, 1, 5, 4], // -y
        [2, 6, 7, 3], // +y
        [0, 4, 6, 2], // -x
        [1, 3, 7, 5], // +x
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh::new(positions, triangles)
}

fn merge(parts: &[TriMesh]) -> TriMesh {
    let mut out = TriMesh::default();
    for m in parts {
        let base = out.positions.len() as u32;
        out.positions.extend_from_slice(&m.positions);
        out.triangles
            .extend(m.triangles.iter().map(|t| t.map(|i| i + base)));
    }
    out
}

fn layout_of(mesh: &TriMesh, options: &PreviewOptions) -> PreviewLayout {
    preview_layout(&mesh.bounds().unwrap(), options).unwrap()
}

/// Pixels of panel `k` (0 front, 1 side, 2 back) that are not background.
fn panel_ink(img: &RgbImage, layout: &PreviewLayout, k: usize, background: [u8; 3]) -> usize {
    let (_, vp, [ox, oy]) = &layout.panels[k];
    let mut n = 0;
    for y in 0..vp.height {
        for x in 0..vp.width {
            if img.get_pixel(ox + x, oy + y).0 != background {
                n += 1;
            }
        }
    }
    n
}

/// The image pixel where world point `p` lands in panel `k`.
fn pixel_of(layout: &PreviewLayout, k: usize, p: Vec3) -> (u32, u32) {
    let (view, vp, [ox, oy]) = &layout.panels[k];
    let px = vp.to_pixel(view.project(p).0);
    (ox + px.x.floor() as u32, oy + px.y.floor() as u32)
}

#[test]
fn silhouettes_have_the_analytic_projected_area() {
    let options = PreviewOptions::default();
    // Unit cube: every view sees a 1 m × 1 m square.
    let cube = cuboid(Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 1.0, 0.5));
    let img = render_preview(&cube, None, &options).unwrap();
    let layout = layout_of(&cube, &options);
    let s = layout.pixels_per_metre;
    for k in 0..3 {
        let got = panel_ink(&img, &layout, k, options.background) as f32;
        let want = s * s;
        assert!(
            (got / want - 1.0).abs() < 0.01,
            "cube view {k}: {got} px, analytic {want}"
        );
    }
    // Sphere of radius 0.3 m: a disc π r² (the icosphere's outline polygon
    // is at most 0.1 % smaller at subdivision 4).
    let sphere = icosphere(Vec3::new(0.0, 1.0, 0.0), 0.3, 4);
    let img = render_preview(&sphere, None, &options).unwrap();
    let layout = layout_of(&sphere, &options);
    let r_px = 0.3 * layout.pixels_per_metre;
    for k in 0..3 {
        let got = panel_ink(&img, &layout, k, options.background) as f32;
        let want = std::f32::consts::PI * r_px * r_px;
        assert!(
            (got / want - 1.0).abs() < 0.02,
            "sphere view {k}: {got} px, analytic {want}"
        );
    }
}

#[test]
fn the_back_view_mirrors_the_front_for_a_mirror_symmetric_body() {
    // Symmetric under z → −z, asymmetric left/right: an L of two boxes and
    // a ball on the right.
    let mesh = merge(&[
        cuboid(Vec3::new(-0.5, 0.0, -0.2), Vec3::new(0.1, 1.0, 0.2)),
        cuboid(Vec3::new(0.1, 0.0, -0.2), Vec3::new(0.5, 0.3, 0.2)),
        icosphere(Vec3::new(0.3, 0.7, 0.0), 0.15, 3),
    ]);
    let options = PreviewOptions::default();
    let img = render_preview(&mesh, None, &options).unwrap();
    let layout = layout_of(&mesh, &options);
    let (_, vp, [fx, fy]) = layout.panels[0];
    let (_, _, [bx, by]) = layout.panels[2];
    let (mut inked, mut differ, mut asymmetric) = (0, 0, 0);
    for y in 0..vp.height {
        for x in 0..vp.width {
            let front = img.get_pixel(fx + x, fy + y).0;
            let back = img.get_pixel(bx + vp.width - 1 - x, by + y).0;
            let same_spot_back = img.get_pixel(bx + x, by + y).0;
            if front != options.background {
                inked += 1;
            }
            if front.iter().zip(back).any(|(a, b)| a.abs_diff(b) > 1) {
                differ += 1;
            }
            if front != same_spot_back {
                asymmetric += 1;
            }
        }
    }
    assert!(inked > 50_000, "front view drew {inked} px");
    // Only edge pixels may round differently.
    assert!(
        (differ as f64) < 0.002 * inked as f64,
        "{differ} of {inked} pixels differ between the front and the mirrored back"
    );
    // And the mirror is not trivially the identity: the L is one-sided.
    assert!(asymmetric as f64 > 0.2 * inked as f64, "{asymmetric}");
}

#[test]
fn a_point_10_mm_off_the_surface_gets_the_10_mm_colour_and_hidden_points_do_not_show() {
    let cube = cuboid(Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 1.0, 0.5));
    let outside = Vec3::new(0.1, 0.6, 0.51); // 10 mm in front of the +Z face
    let inside_near = Vec3::new(-0.2, 0.4, 0.495); // 5 mm behind it
    let inside_deep = Vec3::new(-0.2, 0.2, 0.45); // 50 mm behind it
    let scan = PointCloud::from_positions(vec![outside, inside_near, inside_deep]);
    let options = PreviewOptions::default();
    let img = render_preview(&cube, Some(&scan), &options).unwrap();
    let layout = layout_of(&cube, &options);

    let (x, y) = pixel_of(&layout, 0, outside);
    let want = ramp_color(0.010, options.max_distance_m);
    let got = img.get_pixel(x, y).0;
    assert!(
        got.iter().zip(want).all(|(a, b)| a.abs_diff(b) <= 2),
        "pixel of the 10 mm point is {got:?}, the 10 mm colour is {want:?}"
    );
    assert_eq!(want, [250, 215, 0], "the 10 mm stop of the ramp");
    // 5 mm behind the surface: within the 10 mm tolerance, shown (5 mm colour).
    let (x, y) = pixel_of(&layout, 0, inside_near);
    assert_eq!(
        img.get_pixel(x, y).0,
        ramp_color(0.005, options.max_distance_m)
    );
    // 50 mm behind: hidden, the pixel is the mesh's grey.
    let (x, y) = pixel_of(&layout, 0, inside_deep);
    let p = img.get_pixel(x, y).0;
    assert!(p[0] == p[1] && p[1] == p[2] && p[0] > 0, "{p:?}");
    // Seen from the back the outside point is behind the whole cube: hidden.
    let (x, y) = pixel_of(&layout, 2, outside);
    let p = img.get_pixel(x, y).0;
    assert!(p[0] == p[1] && p[1] == p[2], "{p:?}");
}

#[test]
fn accelerated_distance_matches_the_brute_force_oracle() {
    let mut rng = SplitMix(7);
    let meshes = [
        icosphere(Vec3::new(0.0, 1.0, 0.0), 0.2, 3),
        capsule(Vec3::new(0.0, 0.2, 0.0), Vec3::new(0.1, 1.4, 0.05), 0.15, 3),
        cuboid(Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 1.0, 0.5)),
    ];
    for mesh in &meshes {
        let index = SurfaceDistance::new(mesh).unwrap();
        let b = mesh.bounds().unwrap();
        for _ in 0..400 {
            // Points in the box grown by 10 cm: inside, on and off the surface.
            let t = Vec3::new(rng.f32(), rng.f32(), rng.f32()) * 0.5 + Vec3::splat(0.5);
            let p = b.min - Vec3::splat(0.1) + t * (b.size() + Vec3::splat(0.2));
            let fast = index.distance(p);
            let slow = brute_force_distance(mesh, p);
            assert!(
                (fast - slow).abs() <= 1e-6,
                "point {p}: accelerated {fast}, brute force {slow}"
            );
        }
    }
}

#[test]
fn digits_render_as_distinct_non_empty_glyphs() {
    let digits: Vec<char> = "0123456789".chars().collect();
    let bitmaps: Vec<Vec<bool>> = digits
        .iter()
        .map(|&c| {
            (0..GLYPH_HEIGHT)
                .flat_map(|r| (0..GLYPH_WIDTH).map(move |col| ink(c, col, r)))
                .collect()
        })
        .collect();
    for (i, a) in bitmaps.iter().enumerate() {
        let cells = a.iter().filter(|&&b| b).count();
        assert!(cells >= 7, "digit {} has {cells} inked cells", digits[i]);
        for (j, b) in bitmaps.iter().enumerate().skip(i + 1) {
            assert_ne!(a, b, "digits {} and {} look alike", digits[i], digits[j]);
        }
    }
    // Drawn at scale 2: each cell is 2×2 pixels, the width is 10 cells + gaps.
    let mut img = RgbImage::from_pixel(200, 20, Rgb([255, 255, 255]));
    let inked = draw_text(&mut img, 1, 1, "0123456789", 2, [0, 0, 0]);
    let cells: usize = bitmaps.iter().flatten().filter(|&&b| b).count();
    assert_eq!(inked, cells * 4);
    assert_eq!(text_width("0123456789", 2), (10 * 6 - 1) * 2);
    // "mm" is the lowercase glyph, not the capital.
    assert_ne!(ink('m', 0, 0), ink('M', 0, 0));
}

#[test]
fn the_preview_png_round_trips_at_its_size() {
    let mesh = capsule(Vec3::new(0.0, 0.2, 0.0), Vec3::new(0.0, 1.5, 0.0), 0.18, 3);
    let scan = PointCloud::from_positions(
        mesh.positions
            .iter()
            .map(|&p| p + Vec3::new(0.0, 0.0, 0.004))
            .collect(),
    );
    let options = PreviewOptions::default();
    let img = render_preview(&mesh, Some(&scan), &options).unwrap();
    assert_eq!(img.dimensions(), (1200, 700));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("preview.png");
    write_preview_png(&path, &img).unwrap();
    let back = image::open(&path).unwrap().to_rgb8();
    assert_eq!(back.dimensions(), (1200, 700));
    assert!(back == img, "PNG pixels differ after the round trip");
    // The view labels are drawn in the label band (ink above the panels).
    let label_ink = (0..LABEL_BAND)
        .flat_map(|y| (0..1200).map(move |x| (x, y)))
        .filter(|&(x, y)| back.get_pixel(x, y).0 == options.ink)
        .count();
    assert!(label_ink > 100, "{label_ink} label pixels");
}

#[test]
fn bad_inputs_are_errors_that_name_the_field() {
    let mesh = icosphere(Vec3::ZERO, 0.2, 1);
    let scan = PointCloud::from_positions(vec![Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0)]);
    let err = render_preview(&mesh, Some(&scan), &PreviewOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("positions[1]"), "{err}");
    let options = PreviewOptions {
        width: 10,
        ..Default::default()
    };
    let err = render_preview(&mesh, None, &options)
        .unwrap_err()
        .to_string();
    assert!(err.contains("width") && err.contains("96"), "{err}");
    let empty = TriMesh::new(vec![Vec3::ZERO], vec![]);
    let err = render_preview(&empty, None, &PreviewOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("triangles"), "{err}");
}

#[test]
fn on_the_makehuman_body_the_local_distance_matches_the_oracle_near_the_surface() {
    use scanbooth::body::assets::Assets;
    use scanbooth::body::template::Template;
    let assets = Assets::locate().expect("MakeHuman assets missing: run fixtures/makehuman/fetch");
    let mesh = Template::load(&assets).unwrap().base_body_mesh();
    let normals = mesh.vertex_normals();
    let index = SurfaceDistance::new(&mesh).unwrap();
    let mut rng = SplitMix(11);
    let mut worst = 0f32;
    for _ in 0..300 {
        // A vertex pushed up to 30 mm in or out along its normal, jittered 5 mm.
        let v = rng.below(mesh.positions.len());
        let jitter = Vec3::new(rng.f32(), rng.f32(), rng.f32()) * 0.005;
        let p = mesh.positions[v] + normals[v] * (0.03 * rng.f32()) + jitter;
        worst = worst.max((index.distance(p) - brute_force_distance(&mesh, p)).abs());
    }
    assert!(
        worst <= 1e-6,
        "local distance differs from brute force by up to {worst} m"
    );
}
