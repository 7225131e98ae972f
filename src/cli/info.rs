//! `scanbooth info PATH [--json]`.

use super::{CliError, print_json};
use scanbooth::inspect::{Inspection, inspect};
use std::path::Path;
use std::process::ExitCode;

/// Prints what `path` holds; exits 2 when it has validation problems.
pub fn run(path: &Path, json: bool) -> Result<ExitCode, CliError> {
    let report = inspect(path)?;
    if json {
        print_json(&report)?;
    } else {
        print_text(&report);
    }
    Ok(if report.problems().is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

fn mm(v: f32) -> String {
    format!("{:.1}", v * 1000.0)
}

fn print_bounds(bounds: &Option<scanbooth::geom::Aabb>, unit_m: bool) {
    if let Some(b) = bounds {
        let s = b.size();
        if unit_m {
            println!(
                "bounds      min ({}, {}, {}) mm  max ({}, {}, {}) mm  size {} × {} × {} mm",
                mm(b.min.x),
                mm(b.min.y),
                mm(b.min.z),
                mm(b.max.x),
                mm(b.max.y),
                mm(b.max.z),
                mm(s.x),
                mm(s.y),
                mm(s.z)
            );
        } else {
            println!(
                "bounds      min ({:.4}, {:.4}, {:.4})  max ({:.4}, {:.4}, {:.4})  (file units)",
                b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z
            );
        }
    }
}

pub(super) fn print_problems(problems: &[String]) {
    if problems.is_empty() {
        println!("problems    none");
    } else {
        println!("problems    {}", problems.len());
        for p in problems {
            println!("  - {p}");
        }
    }
}

fn print_text(report: &Inspection) {
    match report {
        Inspection::Ply {
            path,
            encoding,
            vertices,
            triangles,
            polygons_triangulated,
            attributes,
            bounds,
            as_booth_scan,
        } => {
            println!("{}: PLY ({encoding})", path.display());
            println!("vertices    {vertices} ({})", attributes.join(", "));
            println!("triangles   {triangles}");
            if *polygons_triangulated > 0 {
                println!("            ({polygons_triangulated} polygons were fan-triangulated)");
            }
            print_bounds(bounds, true);
            for problem in as_booth_scan {
                println!("as a booth scan: {problem}");
            }
        }
        Inspection::Obj {
            path,
            vertices,
            triangles,
            groups,
            bounds,
        } => {
            println!("{}: OBJ", path.display());
            println!("vertices    {vertices}");
            println!("triangles   {triangles}");
            if !groups.is_empty() {
                println!("groups      {}", groups.len());
                for g in groups.iter().take(20) {
                    println!("  {:<24} {} triangles", g.name, g.triangles);
                }
                if groups.len() > 20 {
                    println!("  … and {} more (use --json for all)", groups.len() - 20);
                }
            }
            print_bounds(bounds, false);
        }
        Inspection::DepthPng {
            path,
            width,
            height,
            valid_pixels,
            raw_range,
        } => {
            println!("{}: 16-bit depth PNG", path.display());
            println!("size        {width} × {height}");
            let total = (*width as usize * *height as usize).max(1);
            println!(
                "valid       {valid_pixels} pixels ({:.1} %)",
                100.0 * *valid_pixels as f64 / total as f64
            );
            if let Some((lo, hi)) = raw_range {
                println!("raw range   {lo} … {hi} (divide by the camera's depth_scale for metres)");
            }
        }
        Inspection::Rig {
            path,
            name,
            cameras,
            problems,
        } => {
            println!(
                "{}: rig `{name}`, {} cameras",
                path.display(),
                cameras.len()
            );
            print_camera_table(cameras);
            print_problems(problems);
        }
        Inspection::Session {
            path,
            id,
            created,
            status,
            cameras,
            shots,
            complete_shots,
            frames,
            unlisted_files,
            problems,
        } => {
            println!("{}: session `{id}`", path.display());
            println!("created     {created}");
            println!("status      {status}");
            println!(
                "cameras     {} ({})",
                cameras.len(),
                cameras
                    .iter()
                    .map(u16::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            println!("shots       {shots} ({complete_shots} complete), {frames} depth frames");
            if *unlisted_files > 0 {
                println!(
                    "unlisted    {unlisted_files} files not in the manifest (written but not acknowledged before an interruption)"
                );
            }
            print_problems(problems);
        }
        Inspection::Model {
            path,
            version,
            encoding,
            software,
            bytes,
            arrays,
            metadata_keys,
        } => {
            println!("{}: model file (format version {version})", path.display());
            println!("encoding    {encoding}");
            println!("written by  {software}");
            println!("size        {bytes} bytes");
            println!("arrays      {}", arrays.len());
            for a in arrays {
                println!("  - {} {} {:?}", a.name, a.dtype, a.shape);
            }
            println!("metadata    {}", metadata_keys.join(", "));
        }
    }
}

/// A rig's cameras, one row each: id, serial, size, focal lengths, depth
/// scale, position (mm) and viewing direction in the world.
pub(super) fn print_camera_table(cameras: &[scanbooth::inspect::CameraSummary]) {
    println!(
        "  {:>3}  {:<14} {:>9}  {:>13}  {:>6}  {:>26}  {:>20}",
        "id", "serial", "size", "fx, fy (px)", "scale", "position (mm)", "looking towards"
    );
    for c in cameras {
        let pos = c.position.map_or("not rigid".into(), |p| {
            format!("{:.0}, {:.0}, {:.0}", p[0] * 1e3, p[1] * 1e3, p[2] * 1e3)
        });
        let dir = c.view_direction.map_or("-".into(), |d| {
            format!("{:+.2}, {:+.2}, {:+.2}", d[0], d[1], d[2])
        });
        println!(
            "  {:>3}  {:<14} {:>9}  {:>13}  {:>6}  {:>26}  {:>20}",
            c.id,
            c.serial,
            format!("{}×{}", c.resolution.0, c.resolution.1),
            format!("{:.1}, {:.1}", c.focal.0, c.focal.1),
            c.depth_scale,
            pos,
            dir
        );
    }
}
