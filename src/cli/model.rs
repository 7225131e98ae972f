//! `scanbooth model build|info|sample`: build a statistical model from a
//! folder of template-topology meshes, show what a model file holds, and
//! synthesise a body from shape coefficients in a pose. The work is in
//! `scanbooth::model::statistical`.

use super::{CliError, print_json};
use glam::{DQuat, DVec3};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use scanbooth::ErrorClass;
use scanbooth::body::assets::Assets;
use scanbooth::geom::TriMesh;
use scanbooth::io::atomic::write_atomic;
use scanbooth::io::obj::read_obj;
use scanbooth::io::ply::{PlyEncoding, encode_mesh_ply, read_ply};
use scanbooth::model::encoding::PoseTarget;
use scanbooth::model::instance::InstancePose;
use scanbooth::model::statistical::{BuildOptions, EncodingKind, Model, ModelEncoder};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

fn bad_input(text: String) -> CliError {
    CliError {
        error: anyhow::anyhow!(text),
        class: ErrorClass::BadInput,
    }
}

fn runtime(text: String) -> CliError {
    CliError {
        error: anyhow::anyhow!(text),
        class: ErrorClass::Runtime,
    }
}

/// The meshes of a folder: every `*.ply` and `*.obj` directly in `dir`,
/// sorted by name, except synth population's rest-pose copies
/// `*.canonical.ply`.
pub fn mesh_files(dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    let entries = std::fs::read_dir(dir).map_err(|e| CliError {
        class: scanbooth::error::classify_io(&e),
        error: anyhow::anyhow!("{}: {e}", dir.display()),
    })?;
    let mut files = Vec::new();
    for entry in entries {
        let path = entry
            .map_err(|e| runtime(format!("{}: {e}", dir.display())))?
            .path();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        if path.is_file()
            && (name.ends_with(".ply") || name.ends_with(".obj"))
            && !name.ends_with(".canonical.ply")
        {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

fn read_mesh(path: &Path) -> Result<TriMesh, CliError> {
    let is_obj = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    if is_obj {
        Ok(read_obj(path)?.to_mesh())
    } else {
        Ok(read_ply(path)?.into_mesh())
    }
}

/// `scanbooth model build DIR --encoding KIND --out MODEL [--components N]`.
pub fn build(
    dir: &Path,
    encoding: &str,
    out: &Path,
    components: Option<usize>,
    json: bool,
) -> Result<ExitCode, CliError> {
    let kind = EncodingKind::parse(encoding).ok_or_else(|| {
        bad_input(format!(
            "--encoding {encoding}: expected local, global, vertex or scape"
        ))
    })?;
    if !dir.is_dir() {
        return Err(bad_input(format!("{}: not a folder", dir.display())));
    }
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty())
        && !parent.is_dir()
    {
        return Err(bad_input(format!(
            "--out {}: the folder {} does not exist",
            out.display(),
            parent.display()
        )));
    }
    let files = mesh_files(dir)?;
    if files.len() < 2 {
        return Err(bad_input(format!(
            "{}: {} mesh file(s) (*.ply, *.obj), a model needs at least 2",
            dir.display(),
            files.len()
        )));
    }
    let t = Instant::now();
    // The template and rig: the embedded default model's (no MakeHuman
    // assets needed); the assets only if the default cannot be used.
    let encoder = match Model::embedded_default().and_then(|d| ModelEncoder::from_model(d, kind)) {
        Ok(e) => e,
        Err(_) => ModelEncoder::from_assets(&Assets::locate()?, kind)?,
    };
    let template = &encoder.template;
    let mut instances = Vec::with_capacity(files.len());
    for f in &files {
        let mesh = read_mesh(f)?;
        if mesh.vertex_count() != template.vertex_count() || mesh.triangles != template.triangles {
            return Err(bad_input(format!(
                "{}: {} vertices and {} triangles, not the template's topology ({} vertices, {} triangles): \
                 give meshes written by `scanbooth register --batch` or `scanbooth synth population`",
                f.display(),
                mesh.vertex_count(),
                mesh.triangles.len(),
                template.vertex_count(),
                template.triangles.len()
            )));
        }
        instances.push(mesh.positions);
    }
    let bar = ProgressBar::with_draw_target(
        Some(instances.len() as u64),
        if json {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        },
    );
    if let Ok(style) = ProgressStyle::with_template("{msg} {bar:30} {pos}/{len} {elapsed}") {
        bar.set_style(style);
    }
    bar.set_message("encode");
    let progress_bar = bar.clone();
    let options = BuildOptions {
        components,
        source: format!("{} meshes of {}", instances.len(), dir.display()),
        progress: Some(Arc::new(move |p| {
            progress_bar.set_message(p.stage);
            progress_bar.set_length(p.total as u64);
            progress_bar.set_position(p.done as u64);
        })),
        ..BuildOptions::default()
    };
    let model = Model::build(&instances, encoder, &options)?;
    bar.finish_and_clear();
    model.write(out)?;
    let bytes = std::fs::metadata(out)
        .map_err(|e| runtime(format!("{}: {e}", out.display())))?
        .len();
    if json {
        print_json(&info_json(&model, out, bytes))?;
    } else {
        println!(
            "built a {} model from {} meshes of {} into {} in {:.1} s",
            kind.name(),
            instances.len(),
            dir.display(),
            out.display(),
            t.elapsed().as_secs_f64()
        );
        println!(
            "  {} components explain {:.2} % of the variance; {} features; {:.2} MB",
            model.pca().n_components(),
            100.0 * model.metadata().explained_variance,
            model.pca().dim(),
            bytes as f64 / 1e6
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn info_json(model: &Model, path: &Path, bytes: u64) -> serde_json::Value {
    let ratios = model.pca().explained_variance_ratio();
    let cumulative: Vec<f64> = ratios
        .iter()
        .scan(0.0, |s, r| {
            *s += r;
            Some(*s)
        })
        .collect();
    serde_json::json!({
        "file": path.display().to_string(),
        "file_bytes": bytes,
        "encoding": model.kind().name(),
        "components": model.pca().n_components(),
        "feature_dim": model.pca().dim(),
        "instances": model.pca().instances(),
        "vertices": model.template().vertex_count(),
        "triangles": model.triangles().len(),
        "bones": model.rig().map(|(e, _)| e.bone_count()),
        "explained_variance": model.metadata().explained_variance,
        "explained_variance_ratio": ratios,
        "cumulative_explained_variance": cumulative,
        "std_devs": model.pca().std_devs(),
        "total_variance": model.pca().total_variance(),
        "metadata": model.metadata(),
    })
}

/// A model read from a file, or the embedded default.
pub(super) enum Loaded {
    File(Box<Model>),
    Default(&'static Model),
}

impl std::ops::Deref for Loaded {
    type Target = Model;
    fn deref(&self) -> &Model {
        match self {
            Loaded::File(m) => m,
            Loaded::Default(m) => m,
        }
    }
}

/// `MODEL`: a model file, or `default` (when no such file exists) for the
/// embedded default model.
pub(super) fn load(path: &Path) -> Result<Loaded, CliError> {
    if path == Path::new("default") && !path.exists() {
        Ok(Loaded::Default(Model::embedded_default()?))
    } else {
        Ok(Loaded::File(Box::new(Model::read(path)?)))
    }
}

/// `scanbooth model info MODEL [--json]`.
pub fn info(path: &Path, json: bool) -> Result<ExitCode, CliError> {
    let model = load(path)?;
    let bytes = match &model {
        Loaded::File(_) => std::fs::metadata(path)
            .map_err(|e| runtime(format!("{}: {e}", path.display())))?
            .len(),
        Loaded::Default(m) => m.to_bytes()?.len() as u64,
    };
    if json {
        print_json(&info_json(&model, path, bytes))?;
        return Ok(ExitCode::SUCCESS);
    }
    let m = model.metadata();
    println!("model       {}", path.display());
    println!("encoding    {}", model.kind().name());
    println!(
        "components  {} of {} instances, explaining {:.2} % of the variance",
        model.pca().n_components(),
        model.pca().instances(),
        100.0 * m.explained_variance
    );
    let ratios = model.pca().explained_variance_ratio();
    let first: Vec<String> = ratios
        .iter()
        .take(10)
        .map(|r| format!("{:.1}", 100.0 * r))
        .collect();
    println!("  first     {} %", first.join(", "));
    println!(
        "sizes       {} features, {} vertices, {} triangles, {}{:.2} MB",
        model.pca().dim(),
        model.template().vertex_count(),
        model.triangles().len(),
        model.rig().map_or(String::new(), |(e, _)| format!(
            "{} bones, ",
            e.bone_count()
        )),
        bytes as f64 / 1e6
    );
    println!(
        "built       {} by {} ({} PCA, components stored as {})",
        m.build_date, m.software, m.pca_method, m.component_storage
    );
    println!("source      {}", m.source);
    println!("attribution {}", m.attribution);
    Ok(ExitCode::SUCCESS)
}

/// A pose file (`--pose POSE.json`, docs/cli.md): local rotations by bone
/// name relative to the canonical pose, as rotation vectors in degrees
/// (axis × angle, in the bone's canonical frame), and the root head (m).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseFile {
    format: String,
    #[serde(default)]
    root_head: Option<[f64; 3]>,
    #[serde(default)]
    rotations_deg: BTreeMap<String, [f64; 3]>,
}

/// The pose format tag.
pub const POSE_FORMAT: &str = "scanbooth-pose-1";

fn read_pose(path: &Path, model: &Model) -> Result<InstancePose, CliError> {
    let (embedding, _) = model.rig().ok_or_else(|| {
        bad_input(format!(
            "--pose {}: the {} model has no skeleton to pose",
            path.display(),
            model.kind().name()
        ))
    })?;
    let text = std::fs::read_to_string(path).map_err(|e| CliError {
        class: scanbooth::error::classify_io(&e),
        error: anyhow::anyhow!("{}: {e}", path.display()),
    })?;
    let de = &mut serde_json::Deserializer::from_str(&text);
    let file: PoseFile = serde_path_to_error::deserialize(de).map_err(|e| {
        bad_input(format!(
            "{}: field `{}`: {}",
            path.display(),
            e.path(),
            e.inner()
        ))
    })?;
    if file.format != POSE_FORMAT {
        return Err(bad_input(format!(
            "{}: field `format`: \"{}\", expected \"{POSE_FORMAT}\"",
            path.display(),
            file.format
        )));
    }
    let mut pose = embedding.canonical_pose();
    if let Some(h) = file.root_head {
        if !h.iter().all(|v| v.is_finite()) {
            return Err(bad_input(format!(
                "{}: field `root_head`: expected 3 finite numbers (m)",
                path.display()
            )));
        }
        pose.root_head = DVec3::from_array(h);
    }
    for (bone, v) in &file.rotations_deg {
        let j = embedding
            .bone_names
            .iter()
            .position(|n| n == bone)
            .ok_or_else(|| {
                bad_input(format!(
                    "{}: field `rotations_deg.{bone}`: no such bone (the model's bones: {})",
                    path.display(),
                    embedding.bone_names.join(", ")
                ))
            })?;
        let r = DVec3::from_array(*v);
        if !r.is_finite() {
            return Err(bad_input(format!(
                "{}: field `rotations_deg.{bone}`: expected 3 finite numbers (degrees)",
                path.display()
            )));
        }
        let angle = r.length().to_radians();
        pose.local_rotations[j] = if angle > 0.0 {
            DQuat::from_axis_angle(r.normalize(), angle)
        } else {
            DQuat::IDENTITY
        };
    }
    Ok(pose)
}

fn parse_coeffs(text: &str) -> Result<Vec<f64>, CliError> {
    text.split(',')
        .map(str::trim)
        .enumerate()
        .map(|(i, s)| {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    bad_input(format!(
                        "--coeffs: value {} `{s}` is not a finite number (standard deviations)",
                        i + 1
                    ))
                })
        })
        .collect()
}

/// `scanbooth model sample MODEL [--coeffs b1,b2,…] [--pose canonical|POSE.json] --out MESH`.
pub fn sample(
    model_path: &Path,
    coeffs: Option<&str>,
    pose: &str,
    out: &Path,
    json: bool,
) -> Result<ExitCode, CliError> {
    let model = load(model_path)?;
    let beta = match coeffs {
        Some(c) if !c.trim().is_empty() => parse_coeffs(c)?,
        _ => Vec::new(),
    };
    if beta.len() > model.pca().n_components() {
        return Err(bad_input(format!(
            "--coeffs: {} values, the model has {} components",
            beta.len(),
            model.pca().n_components()
        )));
    }
    let ext = out
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if ext != "ply" && ext != "obj" {
        return Err(bad_input(format!(
            "--out {}: expected a .ply or .obj file name",
            out.display()
        )));
    }
    let instance_pose;
    let target = if pose == "canonical" {
        PoseTarget::Canonical
    } else {
        instance_pose = read_pose(Path::new(pose), &model)?;
        PoseTarget::Pose(&instance_pose)
    };
    let mesh = model.synthesize(&beta, target)?;
    let bytes = if ext == "ply" {
        encode_mesh_ply(&mesh, PlyEncoding::BinaryLittleEndian)?
    } else {
        obj_bytes(&mesh)
    };
    write_atomic(out, &bytes).map_err(|e| CliError {
        class: scanbooth::error::classify_io(&e),
        error: anyhow::anyhow!("{}: {e}", out.display()),
    })?;
    let (lo, hi) = mesh
        .positions
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    let height = f64::from(hi - lo);
    if json {
        print_json(&serde_json::json!({
            "out": out.display().to_string(),
            "vertices": mesh.vertex_count(),
            "triangles": mesh.triangles.len(),
            "coeffs": beta,
            "pose": pose,
            "height_m": height,
        }))?;
    } else {
        println!(
            "wrote {} ({} vertices, {} triangles, height {:.3} m) from {} coefficient(s), pose {pose}",
            out.display(),
            mesh.vertex_count(),
            mesh.triangles.len(),
            height,
            beta.len()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// A Wavefront OBJ of a triangle mesh (`v` lines in m, 1-based `f` lines).
fn obj_bytes(mesh: &TriMesh) -> Vec<u8> {
    use std::fmt::Write;
    let mut s = String::with_capacity(mesh.vertex_count() * 40 + mesh.triangles.len() * 24);
    s.push_str("# scanbooth model sample (m)\n");
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s.into_bytes()
}
