//! LARAP non-rigid registration: the lattice, the solver's exact
//! cases, and registrations of the MakeHuman template to other people of the
//! population from noisy dense surface samples (never their vertices).

use glam::{DVec3, Vec3};
use scanbooth::body::assets::Assets;
use scanbooth::body::population::{PopulationOptions, make_person, population_detail_modifiers};
use scanbooth::body::shape::Shaper;
use scanbooth::geom::{PointCloud, TriMesh};
use scanbooth::register::larap::eval::{
    align_bounding_boxes, flipped_triangles, sample_surface, surface_distances, vertex_errors,
};
use scanbooth::register::larap::lattice::CORNER_OFFSETS;
use scanbooth::register::larap::{
    LarapError, LarapOptions, LarapSolver, Lattice, LatticeOptions, Termination,
};
use std::collections::HashSet;

/// A closed box surface from `lo` to `hi`, each face an n × n grid.
fn box_mesh(lo: Vec3, hi: Vec3, n: u32) -> TriMesh {
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let size = hi - lo;
    for axis in 0..3 {
        for side in [0u32, 1] {
            let base = positions.len() as u32;
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            for i in 0..=n {
                for j in 0..=n {
                    let mut p = lo;
                    p[axis] += side as f32 * size[axis];
                    p[u] += i as f32 / n as f32 * size[u];
                    p[v] += j as f32 / n as f32 * size[v];
                    positions.push(p);
                }
            }
            for i in 0..n {
                for j in 0..n {
                    let a = base + i * (n + 1) + j;
                    let b = a + n + 1;
                    // Outward orientation.
                    if side == 1 {
                        triangles.push([a, b, a + 1]);
                        triangles.push([a + 1, b, b + 1]);
                    } else {
                        triangles.push([a, a + 1, b]);
                        triangles.push([a + 1, b + 1, b]);
                    }
                }
            }
        }
    }
    TriMesh::new(positions, triangles)
}

/// Brute-force oracle of the active cells of an axis-aligned box surface:
/// a closed cell touches the box's surface when it meets the closed box and
/// is not inside its open interior; with interior fill, every cell meeting
/// the closed box.
fn oracle_cells(l: &Lattice, lo: Vec3, hi: Vec3, fill: bool) -> HashSet<[u32; 3]> {
    let (lo, hi) = (lo.as_dvec3(), hi.as_dvec3());
    let mut out = HashSet::new();
    for z in 0..l.dims[2] {
        for y in 0..l.dims[1] {
            for x in 0..l.dims[0] {
                let c0 = l.origin + DVec3::new(x as f64, y as f64, z as f64) * l.cell_size_m;
                let c1 = c0 + DVec3::splat(l.cell_size_m);
                let meets = c0.cmple(hi).all() && c1.cmpge(lo).all();
                let inside = c0.cmpgt(lo).all() && c1.cmplt(hi).all();
                if meets && (fill || !inside) {
                    out.insert([x, y, z]);
                }
            }
        }
    }
    out
}

#[test]
fn lattice_of_a_box_matches_the_oracle_and_reproduces_vertices() {
    let (lo, hi) = (Vec3::new(0.013, -0.21, 0.4), Vec3::new(0.31, 0.02, 0.52));
    let mesh = box_mesh(lo, hi, 9);
    for fill in [false, true] {
        let l = Lattice::build(
            &mesh,
            &LatticeOptions {
                cell_size_m: 0.05,
                fill_interior: fill,
                split_components: false,
            },
        )
        .unwrap();
        let got: HashSet<[u32; 3]> = l.cells.iter().map(|c| c.grid).collect();
        let want = oracle_cells(&l, lo, hi, fill);
        assert_eq!(got.len(), l.cells.len(), "a grid cell appears twice");
        assert_eq!(got, want, "fill = {fill}");
        // Nodes = distinct corners, edges = distinct cell edges.
        let corners: HashSet<[u32; 3]> = want
            .iter()
            .flat_map(|g| CORNER_OFFSETS.map(|o| [g[0] + o[0], g[1] + o[1], g[2] + o[2]]))
            .collect();
        assert_eq!(l.node_count(), corners.len());
        let mut edges = HashSet::new();
        for g in &want {
            for axis in 0..3 {
                for o in CORNER_OFFSETS {
                    if o[axis] == 0 {
                        let a = [g[0] + o[0], g[1] + o[1], g[2] + o[2]];
                        let mut b = a;
                        b[axis] += 1;
                        edges.insert((a, b));
                    }
                }
            }
        }
        assert_eq!(l.edges.len(), edges.len());
        // α: convex and reproducing every vertex.
        let mut worst = 0.0f64;
        for (v, p) in mesh.positions.iter().enumerate() {
            let a = &l.vertex_weights[v];
            assert!(a.iter().all(|&w| w >= 0.0), "vertex {v}: {a:?}");
            assert!((a.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            worst = worst.max((l.vertex_position(v, &l.nodes) - p.as_dvec3()).length());
        }
        assert!(worst < 1e-6, "α reproduce the vertices to {worst} m");
        eprintln!(
            "box, fill = {fill}: {} cells, {} nodes, {} edges",
            l.cells.len(),
            l.node_count(),
            l.edges.len()
        );
    }
}

#[test]
fn two_plates_in_one_cell_are_split_when_asked() {
    // Two parallel boxes 1 cm apart: with 5 cm cells they share cells;
    // splitting gives each its own nodes.
    let a = box_mesh(Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.2, 0.2, 0.02), 4);
    let b = box_mesh(Vec3::new(0.0, 0.0, 0.03), Vec3::new(0.2, 0.2, 0.05), 4);
    let offset = a.positions.len() as u32;
    let mut positions = a.positions.clone();
    positions.extend_from_slice(&b.positions);
    let mut triangles = a.triangles.clone();
    triangles.extend(b.triangles.iter().map(|t| t.map(|i| i + offset)));
    let mesh = TriMesh::new(positions, triangles);
    let glued = Lattice::build(
        &mesh,
        &LatticeOptions {
            cell_size_m: 0.05,
            ..Default::default()
        },
    )
    .unwrap();
    let split = Lattice::build(
        &mesh,
        &LatticeOptions {
            cell_size_m: 0.05,
            split_components: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(glued.multi_component_cells > 0);
    // No node is shared between a vertex of plate a and one of plate b.
    let nodes_of = |l: &Lattice, range: std::ops::Range<usize>| -> HashSet<u32> {
        range.flat_map(|v| l.vertex_corners(v)).collect()
    };
    let n = mesh.positions.len();
    let o = offset as usize;
    assert!(!nodes_of(&glued, 0..o).is_disjoint(&nodes_of(&glued, o..n)));
    assert!(nodes_of(&split, 0..o).is_disjoint(&nodes_of(&split, o..n)));
    for l in [&glued, &split] {
        for (v, p) in mesh.positions.iter().enumerate() {
            assert!((l.vertex_position(v, &l.nodes) - p.as_dvec3()).length() < 1e-6);
        }
    }
}

#[test]
fn bad_inputs_are_errors_that_name_the_field() {
    let mesh = box_mesh(Vec3::ZERO, Vec3::splat(0.2), 3);
    let e = LarapSolver::new(
        &mesh,
        LarapOptions {
            lattice: LatticeOptions {
                cell_size_m: -1.0,
                ..Default::default()
            },
            ..Default::default()
        },
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("lattice.cell_size_m"), "{e}");
    let mut solver = LarapSolver::new(&mesh, LarapOptions::default()).unwrap();
    let no_normals = PointCloud::from_positions(mesh.positions.clone());
    let e = solver.register(&no_normals, None, &[]).unwrap_err();
    assert!(e.to_string().contains("target.normals"), "{e}");
    let sample = sample_surface(&mesh, 500, 0.0, 1);
    let e = solver
        .register(&sample.cloud, None, &[(99_999, Vec3::ZERO)])
        .unwrap_err();
    assert!(e.to_string().contains("landmarks[0].vertex"), "{e}");
    let e = solver
        .register(&sample.cloud, Some(&mesh.positions[..3]), &[])
        .unwrap_err();
    assert!(
        matches!(e, LarapError::Input { ref field, .. } if field == "init"),
        "{e}"
    );
}

#[test]
fn a_rigidly_moved_box_is_registered_exactly_from_a_rigid_init() {
    let mesh = box_mesh(Vec3::new(-0.1, -0.15, -0.05), Vec3::new(0.1, 0.15, 0.05), 8);
    let q = glam::Quat::from_axis_angle(Vec3::new(0.2, 1.0, 0.1).normalize(), 0.4);
    let t = Vec3::new(0.3, 0.8, -0.1);
    let moved: Vec<Vec3> = mesh.positions.iter().map(|p| q * *p + t).collect();
    let target_mesh = TriMesh::new(moved.clone(), mesh.triangles.clone());
    let sample = sample_surface(&target_mesh, 20_000, 0.0, 3);
    let mut solver = LarapSolver::new(
        &mesh,
        LarapOptions {
            lattice: LatticeOptions {
                cell_size_m: 0.04,
                ..Default::default()
            },
            ..Default::default()
        },
    )
    .unwrap();
    let r = solver.register(&sample.cloud, Some(&moved), &[]).unwrap();
    let e = vertex_errors(&r.vertices, &moved);
    eprintln!(
        "rigid box: mean {:.3} mm, max {:.3} mm",
        e.mean * 1e3,
        e.max * 1e3
    );
    // Surface samples are not vertices: within the sampling density.
    assert!(e.max < 2e-3, "max vertex error {} m", e.max);
}

#[test]
fn reverse_queries_are_capped_by_max_reverse_points() {
    // A box of 486 vertices against 20,000 exact surface samples, reverse
    // pairs from every target point: uncapped, nearly every sample makes a
    // pair; capped at 1,000 queries, at most 1,000 reverse pairs are kept.
    let mesh = box_mesh(Vec3::new(-0.1, -0.15, -0.05), Vec3::new(0.1, 0.15, 0.05), 8);
    let nv = mesh.positions.len();
    let sample = sample_surface(&mesh, 20_000, 0.0, 5);
    let kept_first = |cap: usize| {
        let mut solver = LarapSolver::new(
            &mesh,
            LarapOptions {
                reverse_correspondences: true,
                reverse_stride: 1,
                max_reverse_points: cap,
                ..Default::default()
            },
        )
        .unwrap();
        let r = solver.register(&sample.cloud, None, &[]).unwrap();
        r.iterations.iter().map(|it| it.kept).max().unwrap_or(0)
    };
    let (uncapped, capped) = (kept_first(0), kept_first(1_000));
    eprintln!("kept: uncapped {uncapped}, capped {capped} ({nv} vertices)");
    assert!(uncapped > nv + 15_000, "uncapped kept {uncapped}");
    assert!(capped <= nv + 1_000, "capped kept {capped}");
    assert!(capped > nv + 500, "capped kept {capped}");
}

/// The assets, or a failure saying how to get them.
fn shaper() -> Shaper {
    let assets = Assets::locate()
        .unwrap_or_else(|e| panic!("MakeHuman assets missing ({e}): run fixtures/makehuman/fetch"));
    Shaper::new(&assets).unwrap()
}

/// Person `index` of the population in the template's rest pose, grounded.
fn rest_person(shaper: &Shaper, index: usize) -> TriMesh {
    let options = PopulationOptions {
        seed: 2026,
        ..Default::default()
    };
    let details = population_detail_modifiers(shaper.detail_names());
    let person = make_person(shaper, &options, index, &details).unwrap();
    let mut full = shaper.shape(&person.shape).unwrap();
    shaper.template().ground(&mut full).unwrap();
    shaper.template().body_mesh(&full).unwrap()
}

#[test]
fn rest_pose_people_are_registered_within_the_measured_bounds() {
    let shaper = shaper();
    let template = shaper.template().base_body_mesh();
    let mut solver = LarapSolver::new(&template, LarapOptions::default()).unwrap();
    eprintln!(
        "lattice: {} cells, {} nodes, {} edges, {} multi-component cells",
        solver.lattice().cells.len(),
        solver.lattice().node_count(),
        solver.lattice().edges.len(),
        solver.lattice().multi_component_cells
    );
    for index in [0, 1, 2] {
        let truth = rest_person(&shaper, index);
        let sample = sample_surface(&truth, 100_000, 0.0015, 100 + index as u64);
        let init = align_bounding_boxes(&template.positions, &sample.cloud.positions);
        let t = std::time::Instant::now();
        let r = solver.register(&sample.cloud, Some(&init), &[]).unwrap();
        let elapsed = t.elapsed();
        let start = vertex_errors(&init, &truth.positions);
        let e = vertex_errors(&r.vertices, &truth.positions);
        let registered = TriMesh::new(r.vertices.clone(), template.triangles.clone());
        let clean = surface_distances(&sample.clean, &registered, 3);
        let noisy = surface_distances(&sample.cloud.positions, &registered, 3);
        let s_clean = scanbooth::register::larap::eval::DistanceStats::of(clean);
        let s_noisy = scanbooth::register::larap::eval::DistanceStats::of(noisy);
        eprintln!(
            "person {index}: start {:.1} mm -> vertex error mean {:.2} mm p95 {:.2} mm max {:.1} mm; \
             surface→registered mean {:.2} mm (noisy points {:.2} mm); {} iterations, {:?}, {:.0} ms",
            start.mean * 1e3,
            e.mean * 1e3,
            e.p95 * 1e3,
            e.max * 1e3,
            s_clean.mean * 1e3,
            s_noisy.mean * 1e3,
            r.iterations.len(),
            r.termination,
            elapsed.as_secs_f64() * 1e3
        );
        // Measured 14-17 mm mean, 28-38 mm p95 (docs/larap.md): the goals of
        // 10 / 25 mm are not reached from a bounding-box start (tangential
        // sliding along the limbs); these bounds pin what is reached.
        assert!(
            e.mean < 0.020,
            "person {index}: mean vertex error {} m",
            e.mean
        );
        assert!(
            e.mean < 0.6 * start.mean,
            "person {index}: {} m from {} m",
            e.mean,
            start.mean
        );
        assert!(
            e.p95 < 0.045,
            "person {index}: p95 vertex error {} m",
            e.p95
        );
        assert!(
            s_clean.mean < 0.002,
            "person {index}: surface distance {} m",
            s_clean.mean
        );
        assert!(r.termination != Termination::NoCorrespondences);
        // The energy report is filled in: most vertices keep a correspondence
        // and the last iteration is closer than the first.
        let kept_min = r.iterations.iter().map(|it| it.kept).min().unwrap_or(0);
        eprintln!("  fewest correspondences kept: {kept_min}");
        assert!(kept_min > template.positions.len() / 2, "kept {kept_min}");
        assert!(
            r.iterations
                .iter()
                .all(|it| it.e_reg.is_finite() && it.e_cons.is_finite())
        );
        let (first, last) = (&r.iterations[0], &r.iterations[r.iterations.len() - 1]);
        assert!(last.mean_distance_m < 0.5 * first.mean_distance_m);
    }
}

#[test]
fn a_front_only_scan_gives_no_folds_and_a_plausible_back() {
    let shaper = shaper();
    let template = shaper.template().base_body_mesh();
    let truth = rest_person(&shaper, 3);
    let full = sample_surface(&truth, 150_000, 0.0015, 7);
    let normals = full.cloud.normals.clone().unwrap_or_default();
    let keep: Vec<usize> = (0..full.cloud.len())
        .filter(|&i| normals[i].z > 0.0)
        .collect();
    let mut front =
        PointCloud::from_positions(keep.iter().map(|&i| full.cloud.positions[i]).collect());
    front.normals = Some(keep.iter().map(|&i| normals[i]).collect());
    // The start from the full sample's box (a partial scan's box is only
    // half a body deep).
    let init = align_bounding_boxes(&template.positions, &full.cloud.positions);
    let mut solver = LarapSolver::new(
        &template,
        LarapOptions {
            reverse_correspondences: true,
            ..Default::default()
        },
    )
    .unwrap();
    let r = solver.register(&front, Some(&init), &[]).unwrap();
    let flipped = flipped_triangles(&init, &r.vertices, &template.triangles, 90.0);
    let tn = truth.vertex_normals();
    let (seen, unseen): (Vec<usize>, Vec<usize>) =
        (0..truth.positions.len()).partition(|&v| tn[v].z > 0.0);
    let err = |set: &[usize], pos: &[Vec3]| {
        vertex_errors(
            &set.iter().map(|&v| pos[v]).collect::<Vec<_>>(),
            &set.iter().map(|&v| truth.positions[v]).collect::<Vec<_>>(),
        )
    };
    let (s0, u0) = (err(&seen, &init), err(&unseen, &init));
    let (s1, u1) = (err(&seen, &r.vertices), err(&unseen, &r.vertices));
    eprintln!(
        "front-only: {} points, {flipped} flipped triangles; seen side {:.1} -> {:.2} mm (p95 {:.1}), \
         unseen side {:.1} -> {:.2} mm (p95 {:.1})",
        front.len(),
        s0.mean * 1e3,
        s1.mean * 1e3,
        s1.p95 * 1e3,
        u0.mean * 1e3,
        u1.mean * 1e3,
        u1.p95 * 1e3
    );
    assert_eq!(flipped, 0, "flipped triangles");
    // Measured 15.7 mm (docs/larap.md), as for full scans.
    assert!(s1.mean < 0.020, "seen side {} m", s1.mean);
    // The unseen side is not made worse than the start.
    assert!(
        u1.mean < u0.mean,
        "unseen side {} m vs start {} m",
        u1.mean,
        u0.mean
    );
}

// ---------------------------------------------------------------------------
// Articulated initialisation (DESIGN §5): the template's cmu_mb skeleton and
// LBS posed to the scan, then LARAP.

use scanbooth::body::pose::Poser;
use scanbooth::body::weights::SkinWeights;
use scanbooth::register::articulated::{ArticulatedIcp, ArticulatedOptions};
use scanbooth::register::larap::batch::registration_options;
use scanbooth::register::larap::eval::DistanceStats;

/// The template's articulated model and its skin weights.
fn articulated_model(
    shaper: &Shaper,
    options: ArticulatedOptions,
) -> (ArticulatedIcp, SkinWeights, Vec<String>) {
    let assets = Assets::locate()
        .unwrap_or_else(|e| panic!("MakeHuman assets missing ({e}): run fixtures/makehuman/fetch"));
    let template = shaper.template();
    let poser = Poser::load(&assets, template, "cmu_mb").unwrap();
    let skeleton = poser.skeleton(template, template.full_positions()).unwrap();
    let body = template.base_body_mesh();
    let model = ArticulatedIcp::new(
        &body.positions,
        &body.vertex_normals(),
        &skeleton,
        poser.weights(),
        options,
    )
    .unwrap();
    let names = skeleton
        .bone_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    (model, poser.weights().clone(), names)
}

/// Body region of a bone name (for the per-region report).
fn region_of(bone: &str) -> &'static str {
    let b = bone.to_ascii_lowercase();
    if b.contains("hand") || b.contains("finger") || b.contains("thumb") {
        "hands"
    } else if b.contains("foot") || b.contains("toe") {
        "feet"
    } else if b.contains("leg") || b.contains("hipjoint") {
        "legs"
    } else if b.contains("arm") || b.contains("shoulder") {
        "arms"
    } else if b.contains("neck") || b.contains("head") {
        "head"
    } else {
        "torso"
    }
}

/// Mean error per region (dominant bone of each vertex), as text.
fn region_errors(weights: &SkinWeights, names: &[String], got: &[Vec3], truth: &[Vec3]) -> String {
    let mut acc: std::collections::BTreeMap<&str, (f64, usize)> = Default::default();
    for (v, (a, b)) in got.iter().zip(truth).enumerate() {
        let bone = weights.vertex(v).first().map_or(0, |i| i.bone as usize);
        let e = acc.entry(region_of(&names[bone])).or_default();
        e.0 += f64::from((*a - *b).length());
        e.1 += 1;
    }
    acc.iter()
        .map(|(r, (s, n))| format!("{r} {:.1}", s / *n as f64 * 1e3))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Figures of one registration result against the truth.
struct Figures {
    vertex: DistanceStats,
    surface: DistanceStats,
}

fn figures(got: &[Vec3], truth: &TriMesh, clean: &[Vec3], triangles: &[[u32; 3]]) -> Figures {
    let registered = TriMesh::new(got.to_vec(), triangles.to_vec());
    Figures {
        vertex: vertex_errors(got, &truth.positions),
        surface: DistanceStats::of(surface_distances(clean, &registered, 3)),
    }
}

fn line(label: &str, f: &Figures) -> String {
    format!(
        "{label}: mean {:.2} mm, p95 {:.2} mm, max {:.1} mm, surface {:.2} mm",
        f.vertex.mean * 1e3,
        f.vertex.p95 * 1e3,
        f.vertex.max * 1e3,
        f.surface.mean * 1e3
    )
}

/// Runs bbox + LARAP (when `with_bbox`), articulated alone and
/// articulated + LARAP on one target; returns their figures in that order.
#[allow(clippy::too_many_arguments)]
fn compare(
    label: &str,
    with_bbox: bool,
    model: &ArticulatedIcp,
    solver: &mut LarapSolver,
    weights: &SkinWeights,
    names: &[String],
    template: &TriMesh,
    truth: &TriMesh,
    seed: u64,
) -> (Figures, Figures, Figures) {
    let sample = sample_surface(truth, 100_000, 0.0015, seed);
    let bbox = align_bounding_boxes(&template.positions, &sample.cloud.positions);
    let r0 = if with_bbox {
        solver
            .register(&sample.cloud, Some(&bbox), &[])
            .unwrap()
            .vertices
    } else {
        bbox
    };
    let t = std::time::Instant::now();
    let fit = model.align(&sample.cloud, None).unwrap();
    let t_art = t.elapsed();
    let r1 = solver
        .register(&sample.cloud, Some(&fit.vertices), &[])
        .unwrap();
    let f0 = figures(&r0, truth, &sample.clean, &template.triangles);
    let fa = figures(&fit.vertices, truth, &sample.clean, &template.triangles);
    let f1 = figures(&r1.vertices, truth, &sample.clean, &template.triangles);
    eprintln!("{label}:");
    let what = if with_bbox {
        "bbox + LARAP"
    } else {
        "bbox start"
    };
    eprintln!("  {}", line(what, &f0));
    eprintln!(
        "  {} ({} iterations, {:.0} ms)",
        line("articulated", &fa),
        fit.iterations.len(),
        t_art.as_secs_f64() * 1e3
    );
    eprintln!("  {}", line("articulated + LARAP", &f1));
    eprintln!(
        "  regions, articulated + LARAP: {}",
        region_errors(weights, names, &r1.vertices, &truth.positions)
    );
    (f0, fa, f1)
}

#[test]
fn articulated_start_on_rest_pose_people() {
    let shaper = shaper();
    let template = shaper.template().base_body_mesh();
    let (model, weights, names) = articulated_model(&shaper, ArticulatedOptions::default());
    let mut solver = LarapSolver::new(&template, registration_options()).unwrap();
    for index in [0, 1, 2] {
        let truth = rest_person(&shaper, index);
        let (_, fa, f1) = compare(
            &format!("rest person {index}"),
            false,
            &model,
            &mut solver,
            &weights,
            &names,
            &template,
            &truth,
            100 + index as u64,
        );
        // Measured (docs/larap.md; registration_options(), length scales on
        // the limbs, hips, shoulders and feet): articulated 8.2 / 10.1 /
        // 8.9 mm mean; with LARAP 7.48 / 6.27 / 8.00 mm mean, 19.6 / 24.2 /
        // 24.0 mm p95, surface 0.74-0.85 mm (every scale uniform: p95 20.5 /
        // 24.6 / 25.0 mm). The registration accuracy goal, for every person:
        assert!(
            f1.vertex.mean < 0.010 && f1.vertex.p95 < 0.025 && f1.surface.mean < 0.002,
            "person {index}: goal (mean < 10, p95 < 25, surface < 2 mm): {} / {} / {} m",
            f1.vertex.mean,
            f1.vertex.p95,
            f1.surface.mean
        );
        // Guards at the measured figures.
        assert!(
            fa.vertex.mean < 0.0115,
            "person {index}: articulated mean {} m",
            fa.vertex.mean
        );
        assert!(
            f1.vertex.mean < 0.009,
            "person {index}: mean {} m",
            f1.vertex.mean
        );
        assert!(
            f1.surface.mean < 0.0012,
            "person {index}: surface {} m",
            f1.surface.mean
        );
    }
}

#[test]
fn articulated_start_on_posed_people() {
    let assets = Assets::locate()
        .unwrap_or_else(|e| panic!("MakeHuman assets missing ({e}): run fixtures/makehuman/fetch"));
    let people = scanbooth::synth::people::PeopleGenerator::new(
        &assets,
        PopulationOptions {
            seed: 2026,
            ..Default::default()
        },
    )
    .unwrap();
    let shaper = people.shaper();
    let template = shaper.template().base_body_mesh();
    let (model, weights, names) = articulated_model(shaper, ArticulatedOptions::default());
    let mut solver = LarapSolver::new(&template, registration_options()).unwrap();
    for index in [0, 1, 2] {
        let truth = people.person(index, None).unwrap().mesh;
        let (f0, fa, f1) = compare(
            &format!("posed person {index}"),
            true,
            &model,
            &mut solver,
            &weights,
            &names,
            &template,
            &truth,
            200 + index as u64,
        );
        // Measured (docs/larap.md; length scales on the limbs, hips,
        // shoulders and feet): bbox + LARAP 19-34 mm mean; articulated +
        // LARAP 7.28 / 6.46 / 8.16 mm mean, 20.3 / 24.4 / 23.7 mm p95,
        // surface 0.75-0.87 mm (every scale uniform: p95 21.2 / 27.5 /
        // 24.7 mm). The registration accuracy goal, for every person:
        assert!(
            f1.vertex.mean < 0.010 && f1.vertex.p95 < 0.025 && f1.surface.mean < 0.002,
            "person {index}: goal (mean < 10, p95 < 25, surface < 2 mm): {} / {} / {} m",
            f1.vertex.mean,
            f1.vertex.p95,
            f1.surface.mean
        );
        assert!(
            f1.vertex.mean < 0.009,
            "person {index}: mean {} m",
            f1.vertex.mean
        );
        assert!(
            f1.vertex.mean < 0.7 * f0.vertex.mean,
            "person {index}: {} vs bbox {} m",
            f1.vertex.mean,
            f0.vertex.mean
        );
        // Guard: measured 7.8 / 10.5 / 9.2 mm (uniform scales: 9.4 / 12.1 /
        // 9.8 mm).
        assert!(
            fa.vertex.mean < 0.0115,
            "person {index}: articulated mean {} m",
            fa.vertex.mean
        );
        assert!(
            f1.surface.mean < 0.0012,
            "person {index}: surface {} m",
            f1.surface.mean
        );
    }
    // Without per-bone scales (pose only), person 1.
    let (plain, _, _) = articulated_model(
        shaper,
        ArticulatedOptions {
            bone_scales: false,
            ..Default::default()
        },
    );
    let truth = people.person(1, None).unwrap().mesh;
    let (_, fa, f1) = compare(
        "posed person 1, no bone scales",
        false,
        &plain,
        &mut solver,
        &weights,
        &names,
        &template,
        &truth,
        201,
    );
    assert!(
        f1.vertex.mean < 0.012,
        "no scales: mean {} m",
        f1.vertex.mean
    );
    // Guard: measured 15.5 mm (the per-bone scales bring it to 11.8 mm).
    assert!(
        fa.vertex.mean < 0.017,
        "no scales: articulated mean {} m",
        fa.vertex.mean
    );
}

#[test]
fn articulated_start_on_a_front_only_scan_gives_no_folds() {
    let shaper = shaper();
    let template = shaper.template().base_body_mesh();
    let (model, _, _) = articulated_model(&shaper, ArticulatedOptions::default());
    let truth = rest_person(&shaper, 3);
    let full = sample_surface(&truth, 150_000, 0.0015, 7);
    let normals = full.cloud.normals.clone().unwrap_or_default();
    let keep: Vec<usize> = (0..full.cloud.len())
        .filter(|&i| normals[i].z > 0.0)
        .collect();
    let mut front =
        PointCloud::from_positions(keep.iter().map(|&i| full.cloud.positions[i]).collect());
    front.normals = Some(keep.iter().map(|&i| normals[i]).collect());
    // Start from the full sample's box, as the bounding-box test does.
    let start = model.initial_pose(&full.cloud.positions);
    let fit = model.align(&front, Some(&start)).unwrap();
    let mut solver = LarapSolver::new(
        &template,
        LarapOptions {
            reverse_correspondences: true,
            ..Default::default()
        },
    )
    .unwrap();
    let r = solver.register(&front, Some(&fit.vertices), &[]).unwrap();
    // Folds: triangles turned by more than 90° against the template at rest
    // (the relaxed pose turns none that far) and against the articulated
    // start.
    let flipped = flipped_triangles(&template.positions, &r.vertices, &template.triangles, 90.0);
    let flipped_art = flipped_triangles(
        &template.positions,
        &fit.vertices,
        &template.triangles,
        90.0,
    );
    let flipped_vs_start = flipped_triangles(&fit.vertices, &r.vertices, &template.triangles, 90.0);
    eprintln!(
        "front-only folds: articulated {flipped_art}, LARAP vs rest {flipped}, LARAP vs articulated start {flipped_vs_start}"
    );
    let tn = truth.vertex_normals();
    let (seen, unseen): (Vec<usize>, Vec<usize>) =
        (0..truth.positions.len()).partition(|&v| tn[v].z > 0.0);
    let err = |set: &[usize], pos: &[Vec3]| {
        vertex_errors(
            &set.iter().map(|&v| pos[v]).collect::<Vec<_>>(),
            &set.iter().map(|&v| truth.positions[v]).collect::<Vec<_>>(),
        )
    };
    let (sa, ua) = (err(&seen, &fit.vertices), err(&unseen, &fit.vertices));
    let (s1, u1) = (err(&seen, &r.vertices), err(&unseen, &r.vertices));
    eprintln!(
        "front-only, articulated start: {flipped} flipped; articulated seen {:.2} / unseen {:.2} mm; \
         + LARAP seen {:.2} mm (p95 {:.1}), unseen {:.2} mm (p95 {:.1})",
        sa.mean * 1e3,
        ua.mean * 1e3,
        s1.mean * 1e3,
        s1.p95 * 1e3,
        u1.mean * 1e3,
        u1.p95 * 1e3
    );
    assert_eq!(flipped, 0, "flipped triangles");
    // LBS folds a few triangles (measured 14); LARAP unfolds them.
    assert!(
        flipped_art < 50,
        "articulated start folds {flipped_art} triangles"
    );
    // Guards: measured 6.0 mm seen, 11.6 mm unseen (person 3 of the
    // NHANES-matched population; bbox start: 15.7 / 16.3 mm).
    assert!(s1.mean < 0.008, "seen side {} m", s1.mean);
    assert!(u1.mean < 0.013, "unseen side {} m", u1.mean);
}
