//! The body's measurement and mesh files of a replay: the measurements on
//! the canonical body, `body.ply`/`.obj`, `body_canonical.ply`/`.obj`,
//! `measurements.json`/`.csv` and the skinned `body.glb` (module docs of
//! [`super`] list every output). Units: metres in the meshes, millimetres in
//! the measurement files.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::{Value, json};

use super::error::ReplayError;
use super::files::{ms, write_file};
use crate::geom::TriMesh;
use crate::io::gltf::{GltfBone, SkinnedMesh, write_skinned_glb};
use crate::io::obj::encode_obj;
use crate::io::ply::{PlyEncoding, encode_mesh_ply};
use crate::measure::{Measurements, measure_body};
use crate::model::Model;

/// The measurements on the canonical body and the mesh, measurement and GLB
/// files (in the run's order); the measurements' time (ms).
pub(super) fn measure_and_write(
    model: &Model,
    scan: &TriMesh,
    canonical: &TriMesh,
    out: &Path,
) -> Result<(Measurements, Vec<PathBuf>, f64), ReplayError> {
    let t = Instant::now();
    let measurements = measure_body(canonical)?;
    let measure_ms = ms(t);
    let mut files = Vec::new();
    let mut put = |name: &str, bytes: Vec<u8>| -> Result<(), ReplayError> {
        let path = out.join(name);
        write_file(&path, &bytes)?;
        files.push(path);
        Ok(())
    };
    put(
        "body.ply",
        encode_mesh_ply(scan, PlyEncoding::BinaryLittleEndian)?,
    )?;
    put("body.obj", encode_obj(scan).into_bytes())?;
    put(
        "body_canonical.ply",
        encode_mesh_ply(canonical, PlyEncoding::BinaryLittleEndian)?,
    )?;
    put("body_canonical.obj", encode_obj(canonical).into_bytes())?;
    put("measurements.json", measurements_json(&measurements)?)?;
    let mut csv = Vec::new();
    measurements
        .write_csv(&mut csv)
        .map_err(|source| ReplayError::Io {
            path: out.join("measurements.csv"),
            source,
        })?;
    put("measurements.csv", csv)?;
    let glb = out.join("body.glb");
    write_skinned_glb(&glb, &skinned_canonical(model, canonical)?)?;
    files.push(glb);
    Ok((measurements, files, measure_ms))
}

/// The canonical body as a skinned mesh: its own instance skeleton (bone
/// frames embedded in the mesh) as the bind pose, the model's skin weights.
fn skinned_canonical(model: &Model, canonical: &TriMesh) -> Result<SkinnedMesh, ReplayError> {
    let (embedding, weights) = model.rig().ok_or_else(|| ReplayError::Argument {
        field: "model",
        reason: "the model carries no skeleton".into(),
    })?;
    let skeleton = embedding.embed(&canonical.positions)?;
    let bones = embedding
        .bone_names
        .iter()
        .zip(&embedding.parents)
        .zip(&skeleton.bone_to_world)
        .map(|((name, parent), frame)| GltfBone {
            name: name.clone(),
            parent: parent.map(|p| p as usize),
            bone_to_world: *frame,
        })
        .collect();
    Ok(SkinnedMesh::new(canonical, bones, weights)?)
}

fn measurements_json(m: &Measurements) -> Result<Vec<u8>, ReplayError> {
    let rows: Vec<Value> = m
        .measurements
        .iter()
        .map(|x| {
            json!({
                "id": x.id,
                "name": x.name,
                "iso_8559_1": x.iso_8559_1,
                "kind": x.kind,
                "value_mm": round1(x.value_m * 1e3),
                "max_allowable_error_mm": round1(x.max_allowable_error_m * 1e3),
            })
        })
        .collect();
    let v = json!({
        "definitions_version": m.definitions_version,
        "units": "mm",
        "pose": "canonical",
        "measurements": rows,
    });
    serde_json::to_vec_pretty(&v).map_err(|e| ReplayError::Io {
        path: PathBuf::from("measurements.json"),
        source: std::io::Error::other(e),
    })
}

fn round1(x: f64) -> f64 {
    (x * 10.0).round() / 10.0
}
