//! Import of one camera's intrinsics from Open3D's `PinholeCameraIntrinsic`
//! JSON: `{"width": 640, "height": 480, "intrinsic_matrix": [fx, 0, 0, 0, fy,
//! 0, cx, cy, 1]}` — the 3×3 matrix K stored column-major.

use super::file::parse_json;
use super::{CalibError, CalibProblem, Camera, ProblemKind};
use serde::Deserialize;
use std::path::Path;

/// Pinhole intrinsics read from an Open3D `PinholeCameraIntrinsic` file.
/// Open3D has no distortion model: the lens is ideal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Open3dIntrinsic {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length x (px).
    pub fx: f64,
    /// Focal length y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
}

/// The file as Open3D writes it (unknown fields are refused, as in rig files).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Open3dFile {
    width: u32,
    height: u32,
    /// K column-major: `[K00, K10, K20, K01, K11, K21, K02, K12, K22]`.
    intrinsic_matrix: [f64; 9],
}

/// Reads an Open3D `PinholeCameraIntrinsic` JSON file.
///
/// Errors: [`CalibError::Io`] if it cannot be read; [`CalibError::Parse`] if it
/// is not that format (e.g. a file with `fx`/`fy` fields gives "unknown field
/// `fx`, expected one of `width`, `height`, `intrinsic_matrix`");
/// [`CalibError::Invalid`] if the matrix is not a pinhole matrix (non-zero
/// skew or off-diagonal entries, `K22 ≠ 1`), a focal length is not positive or
/// the principal point is outside the image.
pub fn read_pinhole_intrinsic(path: &Path) -> Result<Open3dIntrinsic, CalibError> {
    let text = std::fs::read_to_string(path).map_err(|source| CalibError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_pinhole_intrinsic(&text, &path.display().to_string())
}

/// Parses Open3D `PinholeCameraIntrinsic` JSON text; `source` names it in errors.
/// See [`read_pinhole_intrinsic`].
pub fn parse_pinhole_intrinsic(text: &str, source: &str) -> Result<Open3dIntrinsic, CalibError> {
    let file: Open3dFile = parse_json(text, source)?;
    let m = file.intrinsic_matrix;
    let mut problems = Vec::new();
    let mut problem = |kind, field: String, message: String| {
        problems.push(CalibProblem {
            kind,
            camera: None,
            field,
            message,
        })
    };
    for (name, v) in [("width", file.width), ("height", file.height)] {
        if v == 0 {
            problem(
                ProblemKind::ImageSize,
                name.into(),
                format!("image {name} must be > 0 px, got 0"),
            );
        }
    }
    // Column-major: m[3] is the skew K01; m[1], m[2], m[5] are K10, K20, K21.
    for (index, expected) in [(1, 0.0), (2, 0.0), (3, 0.0), (5, 0.0), (8, 1.0)] {
        if m[index] != expected {
            problem(
                ProblemKind::NotPinhole,
                format!("intrinsic_matrix[{index}]"),
                format!(
                    "expected {expected} in a pinhole matrix [fx, 0, 0, 0, fy, 0, cx, cy, 1] (column-major), got {}",
                    m[index]
                ),
            );
        }
    }
    let (fx, fy, cx, cy) = (m[0], m[4], m[6], m[7]);
    for (index, name, v) in [(0, "fx", fx), (4, "fy", fy)] {
        if !(v.is_finite() && v > 0.0) {
            problem(
                ProblemKind::FocalLength,
                format!("intrinsic_matrix[{index}]"),
                format!("focal length {name} must be > 0 px and finite, got {v}"),
            );
        }
    }
    for (index, name, v, size) in [(6, "cx", cx, file.width), (7, "cy", cy, file.height)] {
        if size > 0 && !(v.is_finite() && v >= 0.0 && v < f64::from(size)) {
            problem(
                ProblemKind::PrincipalPoint,
                format!("intrinsic_matrix[{index}]"),
                format!("principal point {name} must lie in [0, {size}) px, got {v}"),
            );
        }
    }
    if !problems.is_empty() {
        return Err(CalibError::Invalid {
            source_name: source.to_string(),
            problems,
        });
    }
    Ok(Open3dIntrinsic {
        width: file.width,
        height: file.height,
        fx,
        fy,
        cx,
        cy,
    })
}

impl Open3dIntrinsic {
    /// `base` with its image size and pinhole intrinsics replaced by these and
    /// its distortion cleared (Open3D's model has none). Everything else — id,
    /// device, serial, depth scale and range, `camera_to_world`, sensor model
    /// — comes from `base`. Validate the rig the camera goes into.
    pub fn camera(&self, base: &Camera) -> Camera {
        Camera {
            width: self.width,
            height: self.height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            distortion: None,
            ..base.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skew_and_bad_principal_point_are_all_reported() {
        let text = r#"{"width": 640, "height": 480, "intrinsic_matrix": [525, 0, 0, 2, 525, 0, 700, 239.5, 1]}"#;
        let err = parse_pinhole_intrinsic(text, "k.json").unwrap_err();
        let fields: Vec<_> = err.problems().iter().map(|p| p.field.as_str()).collect();
        assert_eq!(
            fields,
            ["intrinsic_matrix[3]", "intrinsic_matrix[6]"],
            "{err}"
        );
        assert!(err.to_string().starts_with("k.json: "), "{err}");
    }

    #[test]
    fn wrong_matrix_length_names_the_field() {
        let text = r#"{"width": 640, "height": 480, "intrinsic_matrix": [525, 0, 0, 0, 525, 0, 319.5, 239.5]}"#;
        let err = parse_pinhole_intrinsic(text, "k.json").unwrap_err();
        assert!(
            matches!(err, CalibError::Parse { ref path, .. } if path == "intrinsic_matrix"),
            "{err}"
        );
    }
}
