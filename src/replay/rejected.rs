//! What a refused fit leaves behind: the operator must be able to see why.
//!
//! ```text
//! OUT/preview.png   front / side / back of the best fit found, scan points coloured by distance
//! OUT/fit.json      that fit's coefficients, pose and residuals, `"verdict": "rejected"`,
//!                   every check (`checks`), every fit tried (`attempts`) and the error
//! ```
//!
//! (`merged.ply` of a replay is written beside them as for an accepted fit.)
//! No body, measurement or report file is written: nothing downstream may
//! take the refused body for the customer.

use std::path::Path;

use serde_json::{Value, json};

use super::files::{ensure_out, write_file};
use super::{ReplayError, ReplayOptions, Timings, fit_json};
use crate::fit::{FitError, FitResult};
use crate::geom::PointCloud;
use crate::model::Model;
use crate::render::preview::{render_preview, write_preview_png};

/// Writes the diagnostic folder of `best`, a fit that failed its
/// self-check (module docs), and returns the error to report: the refusal,
/// naming the folder.
pub(super) fn write_rejected(
    model: &Model,
    best: &FitResult,
    cloud: &PointCloud,
    out: &Path,
    options: &ReplayOptions,
    source: &Value,
    warnings: &[String],
) -> ReplayError {
    let error = FitError::Rejected {
        reason: best.checks.failures(),
        attempts: best.attempts.len().max(1),
    };
    let written = (|| -> Result<(), ReplayError> {
        ensure_out(out)?;
        let image = render_preview(&best.scan_mesh, Some(cloud), &options.preview)?;
        write_preview_png(&out.join("preview.png"), &image)?;
        let timings = Timings {
            fit_ms: best.total_ms,
            ..Timings::default()
        };
        let mut doc = fit_json(model, best, source, &timings, warnings);
        if let Value::Object(map) = &mut doc {
            map.insert("verdict".into(), json!("rejected"));
            map.insert("error".into(), json!(error.to_string()));
        }
        let path = out.join("fit.json");
        let text = serde_json::to_vec_pretty(&doc).map_err(|e| ReplayError::Io {
            path: path.clone(),
            source: std::io::Error::other(e),
        })?;
        write_file(&path, &text)
    })();
    match written {
        Ok(()) => ReplayError::Rejected {
            out: out.to_path_buf(),
            source: error,
        },
        // The refusal is the news; a folder that could not be written is
        // said after it.
        Err(e) => ReplayError::Argument {
            field: "fit",
            reason: format!("{error}; its diagnostic folder could not be written: {e}"),
        },
    }
}
