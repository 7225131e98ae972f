//! Writes the LARAP peer's inputs and our result, for
//! `benches/peers/trimesh_nricp.py`: the 13,380-vertex template at the rigid
//! start (`start.ply`, template topology), the target (`target.ply`, 200k
//! noisy surface samples with normals of person 1 of the population, seed
//! 2026, in the template's rest pose), the truth (`truth.ply`, same topology),
//! 20k clean surface samples for the surface distance (`clean.ply`), and our
//! figures (`ours.json`: rigid + LARAP and articulated + LARAP, time, mean /
//! p95 per-vertex error, clean samples → registered surface mean).
//!
//! ```text
//! cargo run --release --example export_larap_pair -- OUT_DIR [--person I] [--posed]
//! ```
//!
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`). Also prints the
//! time split of the articulated start (skinning + neighbours, Jacobians,
//! LM solves).
use scanbooth::body::assets::Assets;
use scanbooth::body::population::{PopulationOptions, make_person, population_detail_modifiers};
use scanbooth::body::shape::Shaper;
use scanbooth::geom::{PointCloud, TriMesh};
use scanbooth::io::ply::{PlyEncoding, write_cloud_ply, write_mesh_ply};
use scanbooth::register::larap::LarapOptions;
use scanbooth::register::larap::batch::{BodyRegistrar, StartMethod};
use scanbooth::register::larap::eval::{
    DistanceStats, sample_surface, surface_distances, vertex_errors,
};
use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(
        args.first()
            .ok_or("usage: export_larap_pair OUT_DIR [--person I] [--posed]")?,
    );
    let index: usize = match args.iter().position(|a| a == "--person") {
        Some(k) => args.get(k + 1).ok_or("--person needs an index")?.parse()?,
        None => 1,
    };
    let posed = args.iter().any(|a| a == "--posed");
    std::fs::create_dir_all(&out)?;
    let assets = Assets::locate()?;
    let options = PopulationOptions {
        seed: 2026,
        ..Default::default()
    };
    let truth = if posed {
        let people = scanbooth::synth::people::PeopleGenerator::new(&assets, options)?;
        people.person(index, None)?.mesh
    } else {
        let shaper = Shaper::new(&assets)?;
        let details = population_detail_modifiers(shaper.detail_names());
        let person = make_person(&shaper, &options, index, &details)?;
        let mut full = shaper.shape(&person.shape)?;
        shaper.template().ground(&mut full)?;
        shaper.template().body_mesh(&full)?
    };
    let sample = sample_surface(&truth, 200_000, 0.0015, 11);
    let clean = sample_surface(&truth, 20_000, 0.0, 12).clean;
    // Experiment flags: --strides a,b,c (articulated vertex stride per stage),
    // --max-reverse N, --tol T (defaults: ArticulatedOptions::default()).
    let mut art = scanbooth::register::articulated::ArticulatedOptions::default();
    if let Some(k) = args.iter().position(|a| a == "--strides") {
        let list = args.get(k + 1).ok_or("--strides needs a,b,c")?;
        for (stage, v) in art.stages.iter_mut().zip(list.split(',')) {
            stage.vertex_stride = v.parse()?;
        }
    }
    if let Some(k) = args.iter().position(|a| a == "--max-reverse") {
        art.max_reverse_points = args.get(k + 1).ok_or("--max-reverse needs N")?.parse()?;
    }
    if let Some(k) = args.iter().position(|a| a == "--tol") {
        art.tolerance = args.get(k + 1).ok_or("--tol needs T")?.parse()?;
    }
    if let Some(k) = args.iter().position(|a| a == "--iters") {
        let list = args.get(k + 1).ok_or("--iters needs a,b,c")?;
        for (stage, v) in art.stages.iter_mut().zip(list.split(',')) {
            stage.iterations = v.parse()?;
        }
    }
    // --no-larap-reverse: plain LarapOptions::default().
    let mut larap = scanbooth::register::larap::batch::registration_options();
    if args.iter().any(|a| a == "--no-larap-reverse") {
        larap = LarapOptions::default();
    }
    if let Some(k) = args.iter().position(|a| a == "--larap-reverse-stride") {
        larap.reverse_stride = args.get(k + 1).ok_or("needs N")?.parse()?;
    }
    if let Some(k) = args.iter().position(|a| a == "--last-gamma") {
        let g: f64 = args.get(k + 1).ok_or("--last-gamma needs γ")?.parse()?;
        if let Some(last) = larap.stages.last_mut() {
            last.gamma = g;
        }
    }
    let registrar = BodyRegistrar::from_assets_with(&assets, art, larap)?;
    let template = registrar.template().clone();
    let mut solver = registrar.solver()?;

    let mut results = Vec::new();
    for method in [StartMethod::Rigid, StartMethod::Articulated] {
        // Warm-up, then the measured run (same result: everything is seeded).
        registrar.register(&mut solver, &sample.cloud, method, &[], "target")?;
        let t = Instant::now();
        let r = registrar.register(&mut solver, &sample.cloud, method, &[], "target")?;
        let total_ms = t.elapsed().as_secs_f64() * 1e3;
        let e = vertex_errors(&r.larap.vertices, &truth.positions);
        let mesh = TriMesh::new(r.larap.vertices.clone(), template.triangles.clone());
        let s = DistanceStats::of(surface_distances(&clean, &mesh, 3));
        let e0 = vertex_errors(&r.start, &truth.positions);
        eprintln!(
            "{method:?} + LARAP: start {:.1} mm ({:.0} ms) -> mean {:.2} mm, p95 {:.2} mm, surface {:.2} mm; \
             LARAP {:.0} ms, total {total_ms:.0} ms",
            e0.mean * 1e3,
            r.report.start_ms,
            e.mean * 1e3,
            e.p95 * 1e3,
            s.mean * 1e3,
            r.report.larap_ms
        );
        if method == StartMethod::Rigid {
            let start = TriMesh::new(r.start.clone(), template.triangles.clone());
            write_mesh_ply(
                &out.join("start.ply"),
                &start,
                PlyEncoding::BinaryLittleEndian,
            )?;
        } else {
            let fit = registrar.start(&sample.cloud, method)?;
            let sum =
                |f: &dyn Fn(&scanbooth::register::articulated::ArticulatedIteration) -> f64| {
                    fit.iterations.iter().map(f).sum::<f64>() * 1e3
                };
            eprintln!(
                "articulated split over {} iterations: skinning + neighbours {:.0} ms, Jacobians {:.0} ms, \
                 LM solves + energies {:.0} ms",
                fit.iterations.len(),
                sum(&|it| it.nn_time.as_secs_f64()),
                sum(&|it| it.jacobian_time.as_secs_f64()),
                sum(&|it| it.solve_time.as_secs_f64())
            );
        }
        results.push(serde_json::json!({
            "method": format!("{method:?} + LARAP"),
            "time_ms": total_ms,
            "start_ms": r.report.start_ms,
            "larap_ms": r.report.larap_ms,
            "start_mean_mm": e0.mean * 1e3,
            "mean_mm": e.mean * 1e3,
            "p95_mm": e.p95 * 1e3,
            "surface_mm": s.mean * 1e3,
        }));
    }
    write_cloud_ply(
        &out.join("target.ply"),
        &sample.cloud,
        PlyEncoding::BinaryLittleEndian,
    )?;
    write_cloud_ply(
        &out.join("clean.ply"),
        &PointCloud::from_positions(clean),
        PlyEncoding::BinaryLittleEndian,
    )?;
    write_mesh_ply(
        &out.join("truth.ply"),
        &truth,
        PlyEncoding::BinaryLittleEndian,
    )?;
    std::fs::write(
        out.join("ours.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "person": index,
            "posed": posed,
            "target_points": sample.cloud.len(),
            "template_vertices": template.positions.len(),
            "results": results,
        }))?,
    )?;
    eprintln!("wrote {}", out.display());
    Ok(())
}
