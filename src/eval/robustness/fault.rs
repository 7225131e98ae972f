//! The camera faults the robustness sweep breaks a recorded session with,
//! each as a booth meets it: a camera that sent nothing, a `depth_scale` 10×
//! off in the rig file, and a lens cap (a frame without any depth).
//!
//! A fault edits the session folder in place: `session.json` (the rig's
//! camera, the shot's frame list) and, for the lens cap, the frame file with
//! its CRC. Both are written atomically.

use crate::eval::EvalError;
use crate::io::atomic::write_atomic;
use crate::io::depth_png::{DepthImage, encode_depth_png};
use serde::Serialize;
use serde_json::{Value, json};
use std::path::Path;

/// How one camera of a session is broken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum CameraFault {
    /// Every camera sound.
    None,
    /// The camera's frame is missing from the shot (it sent nothing).
    Dropped {
        /// The camera id.
        camera: u16,
    },
    /// The rig file's `depth_scale` of the camera is this factor off.
    DepthScale {
        /// The camera id.
        camera: u16,
        /// The factor.
        factor: f64,
    },
    /// Every pixel of the camera's frame without depth.
    LensCap {
        /// The camera id.
        camera: u16,
    },
}

impl CameraFault {
    /// The broken camera, if any.
    pub fn camera(&self) -> Option<u16> {
        match *self {
            CameraFault::None => None,
            CameraFault::Dropped { camera }
            | CameraFault::DepthScale { camera, .. }
            | CameraFault::LensCap { camera } => Some(camera),
        }
    }

    /// A short label (`none`, `dropped 3`, `depth_scale×10 3`, `lens_cap 3`).
    pub fn label(&self) -> String {
        match *self {
            CameraFault::None => "none".into(),
            CameraFault::Dropped { camera } => format!("dropped {camera}"),
            CameraFault::DepthScale { camera, factor } => {
                format!("depth_scale×{factor} {camera}")
            }
            CameraFault::LensCap { camera } => format!("lens_cap {camera}"),
        }
    }
}

fn bad(dir: &Path, field: &str, reason: impl Into<String>) -> EvalError {
    crate::eval::bad(
        dir.join("session.json").display().to_string(),
        field,
        reason,
    )
}

/// Breaks shot 0 of the session in `dir` with `fault` (module docs).
pub fn apply_fault(dir: &Path, fault: CameraFault) -> Result<(), EvalError> {
    let Some(camera) = fault.camera() else {
        return Ok(());
    };
    let path = dir.join("session.json");
    let bytes = std::fs::read(&path).map_err(|source| EvalError::Io {
        path: path.clone(),
        source,
    })?;
    let mut m: Value =
        serde_json::from_slice(&bytes).map_err(|e| bad(dir, "session.json", e.to_string()))?;
    let cams = m["rig"]["cameras"]
        .as_array()
        .ok_or_else(|| bad(dir, "rig.cameras", "expected an array"))?;
    let c = cams
        .iter()
        .position(|x| x["id"] == json!(camera))
        .ok_or_else(|| bad(dir, "rig.cameras", format!("no camera {camera}")))?;
    let frames = m["shots"][0]["frames"]
        .as_array()
        .ok_or_else(|| bad(dir, "shots[0].frames", "expected an array"))?;
    let f = frames
        .iter()
        .position(|x| x["camera"] == json!(camera))
        .ok_or_else(|| {
            bad(
                dir,
                "shots[0].frames",
                format!("no frame of camera {camera}"),
            )
        })?;
    match fault {
        CameraFault::None => {}
        CameraFault::DepthScale { factor, .. } => {
            let s = m["rig"]["cameras"][c]["depth_scale"]
                .as_f64()
                .ok_or_else(|| bad(dir, "depth_scale", "expected a number"))?;
            m["rig"]["cameras"][c]["depth_scale"] = json!(s * factor);
        }
        CameraFault::LensCap { .. } => {
            let (w, h) = (
                m["rig"]["cameras"][c]["width"].as_u64().unwrap_or(0) as u32,
                m["rig"]["cameras"][c]["height"].as_u64().unwrap_or(0) as u32,
            );
            let file = m["shots"][0]["frames"][f]["file"]
                .as_str()
                .ok_or_else(|| bad(dir, "file", "expected a file name"))?
                .to_string();
            let png = encode_depth_png(&DepthImage::new(w, h))
                .map_err(|e| bad(dir, "frame", e.to_string()))?;
            write_atomic(&dir.join(&file), &png).map_err(|source| EvalError::Io {
                path: dir.join(&file),
                source,
            })?;
            m["shots"][0]["frames"][f]["crc32"] = json!(crc32fast::hash(&png));
        }
        CameraFault::Dropped { .. } => {
            let shot = &mut m["shots"][0];
            let removed = shot["frames"]
                .as_array_mut()
                .map(|a| a.remove(f))
                .unwrap_or(Value::Null);
            if let Some(file) = removed["file"].as_str() {
                let _ = std::fs::remove_file(dir.join(file));
            }
            shot["complete"] = json!(false);
            let mut missing: Vec<u64> = shot["missing"]
                .as_array()
                .map(|a| a.iter().filter_map(Value::as_u64).collect())
                .unwrap_or_default();
            missing.push(u64::from(camera));
            shot["missing"] = json!(missing);
        }
    }
    let text =
        serde_json::to_vec_pretty(&m).map_err(|e| bad(dir, "session.json", e.to_string()))?;
    write_atomic(&path, &text).map_err(|source| EvalError::Io { path, source })
}
