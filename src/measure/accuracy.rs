//! Measurement accuracy after ISO 20685-1: a body's measurements (e.g. of a
//! fitted body) compared one by one with the same measurements of a
//! reference (the ground-truth body, or the same person in another pose),
//! each difference against the maximum allowable error attached to the
//! measurement ([`super::body::mae`]), and the share of measurements within.
//!
//! The measurements are defined on the canonical (rest) pose, so the
//! reference of a synthetic session is its ground-truth body **in the
//! canonical pose**; the session keeps the posed truth
//! (`ground_truth/body.ply`) and who it is (`ground_truth/body.json`, the
//! person's shape parameters), from which [`canonical_truth`] regenerates
//! the canonical body with the MakeHuman assets, exactly as
//! `synth::people` made it (shape, ground, skin).
//!
//! Units: metres in the values, millimetres in [`Accuracy::table_mm`].

use super::MeasureError;
use super::body::{Kind, Measurements, measure_body};
use crate::body::assets::BodyError;
use crate::body::shape::{ShapeParams, Shaper};
use crate::error::{Classify, ErrorClass, classify_io};
use crate::geom::TriMesh;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why an accuracy comparison could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AccuracyError {
    /// The two measurement sets do not hold the same measurements.
    #[error("measurements: {message}")]
    Mismatch {
        /// What differs (names the measurement id or the version).
        message: String,
    },
    /// Measuring a body failed.
    #[error(transparent)]
    Measure(#[from] MeasureError),
    /// The ground-truth record could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The ground-truth record is not what [`canonical_truth`] expects.
    #[error("{path}: field `{field}`: {message}")]
    Record {
        /// The file.
        path: PathBuf,
        /// The JSON field.
        field: &'static str,
        /// What was wrong and what was expected.
        message: String,
    },
    /// Shaping the body from the record failed.
    #[error(transparent)]
    Body(#[from] BodyError),
}

impl Classify for AccuracyError {
    fn class(&self) -> ErrorClass {
        match self {
            AccuracyError::Mismatch { .. } | AccuracyError::Record { .. } => ErrorClass::BadInput,
            AccuracyError::Measure(e) => e.class(),
            AccuracyError::Io { source, .. } => classify_io(source),
            AccuracyError::Body(e) => e.class(),
        }
    }
}

/// One measurement of a body against the same measurement of the reference.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Comparison {
    /// Measurement id (e.g. `waist_girth`).
    pub id: &'static str,
    /// English name.
    pub name: &'static str,
    /// What it is.
    pub kind: Kind,
    /// The reference's value (m).
    pub reference_m: f64,
    /// The measured body's value (m).
    pub measured_m: f64,
    /// `measured_m − reference_m` (m).
    pub diff_m: f64,
    /// ISO 20685-1 maximum allowable error of this measurement (m).
    pub max_allowable_error_m: f64,
    /// `|diff_m| ≤ max_allowable_error_m`.
    pub within: bool,
}

/// Every measurement of a body against the reference's, in report order.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Accuracy {
    /// Version of the measurement definitions both sets were taken with.
    pub definitions_version: u32,
    /// One row per measurement.
    pub rows: Vec<Comparison>,
}

impl Accuracy {
    /// How many measurements are within their allowable error.
    pub fn within_count(&self) -> usize {
        self.rows.iter().filter(|r| r.within).count()
    }

    /// The share of measurements within their allowable error (0…1; 0 for
    /// no rows).
    pub fn share_within(&self) -> f64 {
        if self.rows.is_empty() {
            0.0
        } else {
            self.within_count() as f64 / self.rows.len() as f64
        }
    }

    /// The row of measurement `id`, if present.
    pub fn get(&self, id: &str) -> Option<&Comparison> {
        self.rows.iter().find(|r| r.id == id)
    }

    /// A Markdown table in millimetres (1 decimal): id, reference, measured,
    /// difference, allowable error, within; `reference` / `measured` name
    /// the two columns (e.g. "truth", "fitted"). The last line gives the
    /// share within.
    pub fn table_mm(&self, reference: &str, measured: &str) -> String {
        let mut s = format!(
            "| id | {reference} (mm) | {measured} (mm) | diff (mm) | ISO 20685-1 max (mm) | within |\n|---|---|---|---|---|---|\n"
        );
        for r in &self.rows {
            // Writing into a String cannot fail.
            let _ = writeln!(
                s,
                "| {} | {:.1} | {:.1} | {:+.1} | {:.0} | {} |",
                r.id,
                r.reference_m * 1e3,
                r.measured_m * 1e3,
                r.diff_m * 1e3,
                r.max_allowable_error_m * 1e3,
                if r.within { "yes" } else { "no" }
            );
        }
        let _ = writeln!(
            s,
            "\nwithin: {} of {} ({:.0} %)",
            self.within_count(),
            self.rows.len(),
            100.0 * self.share_within()
        );
        s
    }
}

/// Compares `measured` with `reference` measurement by measurement (the
/// rows in `reference`'s order). The allowable error is the reference's
/// (the definition's). Errors when the definitions versions differ, when a
/// measurement of one set is missing from the other (naming its id), or
/// when the two disagree on a measurement's allowable error.
pub fn compare(
    reference: &Measurements,
    measured: &Measurements,
) -> Result<Accuracy, AccuracyError> {
    if reference.definitions_version != measured.definitions_version {
        return Err(AccuracyError::Mismatch {
            message: format!(
                "definitions_version: reference {} vs measured {}: expected the same version",
                reference.definitions_version, measured.definitions_version
            ),
        });
    }
    if let Some(extra) = measured
        .measurements
        .iter()
        .find(|m| reference.get(m.id).is_none())
    {
        return Err(AccuracyError::Mismatch {
            message: format!("`{}` is measured but not in the reference", extra.id),
        });
    }
    let rows = reference
        .measurements
        .iter()
        .map(|r| {
            let m = measured.get(r.id).ok_or_else(|| AccuracyError::Mismatch {
                message: format!("`{}` is in the reference but was not measured", r.id),
            })?;
            if m.max_allowable_error_m != r.max_allowable_error_m {
                return Err(AccuracyError::Mismatch {
                    message: format!(
                        "`{}`: allowable error {} m vs {} m: expected the same definition",
                        r.id, r.max_allowable_error_m, m.max_allowable_error_m
                    ),
                });
            }
            let diff_m = m.value_m - r.value_m;
            Ok(Comparison {
                id: r.id,
                name: r.name,
                kind: r.kind,
                reference_m: r.value_m,
                measured_m: m.value_m,
                diff_m,
                max_allowable_error_m: r.max_allowable_error_m,
                within: diff_m.abs() <= r.max_allowable_error_m,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Accuracy {
        definitions_version: reference.definitions_version,
        rows,
    })
}

/// `measured` against the measurements of `truth_canonical` (a body mesh
/// of the template's topology in the canonical pose, m, +Y up, facing +Z:
/// [`measure_body`]'s input).
pub fn against_truth(
    measured: &Measurements,
    truth_canonical: &TriMesh,
) -> Result<Accuracy, AccuracyError> {
    compare(&measure_body(truth_canonical)?, measured)
}

/// The shape parameters of a ground-truth record (`ground_truth/body.json`
/// of a synthetic session, format `scanbooth-synthetic-person-1`): its
/// field `person.shape`. `path` names the file in errors.
pub fn truth_shape(json: &str, path: &Path) -> Result<ShapeParams, AccuracyError> {
    let record = |field: &'static str, message: String| AccuracyError::Record {
        path: path.to_path_buf(),
        field,
        message,
    };
    let value: serde_json::Value =
        serde_json::from_str(json).map_err(|e| record("(document)", format!("not JSON: {e}")))?;
    match value.get("format").and_then(|f| f.as_str()) {
        Some("scanbooth-synthetic-person-1") => {}
        other => {
            return Err(record(
                "format",
                format!("got {other:?}, expected \"scanbooth-synthetic-person-1\""),
            ));
        }
    }
    let shape = value
        .get("person")
        .and_then(|p| p.get("shape"))
        .ok_or_else(|| {
            record(
                "person.shape",
                "missing: expected the shape parameters".into(),
            )
        })?;
    serde_json::from_value(shape.clone()).map_err(|e| {
        record(
            "person.shape",
            format!("{e}: expected {{\"macros\": {{…}}, \"details\": [[name, value], …]}}"),
        )
    })
}

/// The canonical-pose ground truth of a synthetic session: reads
/// `truth_json` (`ground_truth/body.json`), shapes the person with
/// `shaper` (the MakeHuman assets), grounds it (lowest skin vertex at
/// y = 0) and returns the skin (13,380 body vertices, m, +Y up, facing
/// +Z): the same mesh as `SyntheticPerson::canonical` when it was recorded.
pub fn canonical_truth(shaper: &Shaper, truth_json: &Path) -> Result<TriMesh, AccuracyError> {
    let text = std::fs::read_to_string(truth_json).map_err(|source| AccuracyError::Io {
        path: truth_json.to_path_buf(),
        source,
    })?;
    let shape = truth_shape(&text, truth_json)?;
    let full = shaper.shape_grounded(&shape)?;
    Ok(shaper.template().body_mesh(&full)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::Measurement;

    fn set(values: &[(&'static str, f64, f64)]) -> Measurements {
        Measurements {
            definitions_version: 2,
            measurements: values
                .iter()
                .map(|&(id, v, mae)| Measurement {
                    id,
                    name: id,
                    iso_8559_1: None,
                    kind: Kind::Girth,
                    value_m: v,
                    max_allowable_error_m: mae,
                })
                .collect(),
        }
    }

    #[test]
    fn differences_and_share_within() {
        // c's values and bound are binary-exact: the difference equals the
        // bound, and the bound is inclusive.
        let truth = set(&[("a", 1.0, 0.004), ("b", 0.5, 0.009), ("c", 0.25, 0.0078125)]);
        // a: +3 mm (within 4), b: −9.5 mm (outside 9), c: −7.8125 mm (at it).
        let fit = set(&[
            ("c", 0.2421875, 0.0078125),
            ("a", 1.003, 0.004),
            ("b", 0.4905, 0.009),
        ]);
        let acc = compare(&truth, &fit).unwrap();
        let ids: Vec<_> = acc.rows.iter().map(|r| r.id).collect();
        assert_eq!(ids, ["a", "b", "c"], "reference order");
        assert!((acc.rows[0].diff_m - 0.003).abs() < 1e-12);
        assert!(acc.rows[0].within);
        assert!((acc.rows[1].diff_m + 0.0095).abs() < 1e-12);
        assert!(!acc.rows[1].within);
        assert_eq!(acc.rows[2].diff_m, -0.0078125);
        assert!(acc.rows[2].within);
        assert_eq!(acc.within_count(), 2);
        assert!((acc.share_within() - 2.0 / 3.0).abs() < 1e-12);
        let table = acc.table_mm("truth", "fitted");
        assert!(
            table.contains("| b | 500.0 | 490.5 | -9.5 | 9 | no |"),
            "{table}"
        );
        assert!(table.contains("within: 2 of 3 (67 %)"), "{table}");
    }

    #[test]
    fn missing_or_extra_measurements_are_named() {
        let truth = set(&[("a", 1.0, 0.004), ("b", 0.5, 0.009)]);
        let e = compare(&truth, &set(&[("a", 1.0, 0.004)])).unwrap_err();
        assert!(e.to_string().contains("`b` is in the reference"), "{e}");
        let e = compare(&set(&[("a", 1.0, 0.004)]), &truth).unwrap_err();
        assert!(e.to_string().contains("`b` is measured but not"), "{e}");
        let mut v1 = set(&[("a", 1.0, 0.004)]);
        v1.definitions_version = 1;
        let e = compare(&v1, &set(&[("a", 1.0, 0.004)])).unwrap_err();
        assert!(
            e.to_string().contains("definitions_version: reference 1"),
            "{e}"
        );
        let e = compare(&set(&[("a", 1.0, 0.004)]), &set(&[("a", 1.0, 0.005)])).unwrap_err();
        assert!(e.to_string().contains("`a`: allowable error"), "{e}");
        assert_eq!(e.class(), ErrorClass::BadInput);
    }

    #[test]
    fn truth_records_name_the_file_and_field() {
        let path = Path::new("s/ground_truth/body.json");
        let e = truth_shape("{\"format\": \"other\"}", path).unwrap_err();
        assert!(e.to_string().contains("body.json: field `format`"), "{e}");
        let e = truth_shape(
            "{\"format\": \"scanbooth-synthetic-person-1\", \"person\": {}}",
            path,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("field `person.shape`: missing"),
            "{e}"
        );
        let e = truth_shape(
            "{\"format\": \"scanbooth-synthetic-person-1\", \"person\": {\"shape\": {\"macros\": 3}}}",
            path,
        )
        .unwrap_err();
        assert!(e.to_string().contains("field `person.shape`"), "{e}");
        let e = truth_shape("not json", path).unwrap_err();
        assert!(e.to_string().contains("not JSON"), "{e}");
        let good = r#"{"format": "scanbooth-synthetic-person-1", "person": {"shape": {
            "macros": {"gender": 0.0, "age": 0.5, "muscle": 0.5, "weight": 0.5, "height": 0.5,
                       "proportions": 0.5, "african": 0.25, "asian": 0.25, "caucasian": 0.5},
            "details": [["neck/x-decr|incr", 0.25]]}}}"#;
        let shape = truth_shape(good, path).unwrap();
        assert_eq!(shape.details, vec![("neck/x-decr|incr".to_string(), 0.25)]);
        assert_eq!(shape.macros.caucasian, 0.5);
    }
}
