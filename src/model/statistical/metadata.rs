//! The metadata every model carries ([`ModelMetadata`], `metadata.model`
//! of the file): software, encoding, training instances and their source,
//! build date (UTC, `YYYY-MM-DD`), components and explained variance, the
//! PCA method, the component storage, the attribution and the training
//! data's mean pose; and the civil-date arithmetic of the build date.

use super::EncodingKind;
use serde::{Deserialize, Serialize};

/// The attribution every model carries (the template, rig and weights come
/// from MakeHuman's CC0 assets).
pub const ATTRIBUTION: &str = "derived from MakeHuman CC0 assets via anny 0.6.2";

/// Metadata of a model (`metadata.model` of the file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelMetadata {
    /// The software that built it (`scanbooth 0.1.0`).
    pub software: String,
    /// The encoding.
    pub encoding: EncodingKind,
    /// Instances the PCA was fitted on.
    pub instances: usize,
    /// Where the instances came from.
    pub source: String,
    /// Build date (UTC, `YYYY-MM-DD`).
    pub build_date: String,
    /// Components kept.
    pub components: usize,
    /// Fraction of the total variance the kept components explain.
    pub explained_variance: f64,
    /// Feature dimension D.
    pub feature_dim: usize,
    /// `gram` or `randomized`.
    pub pca_method: String,
    /// How the components are stored (`f32` or `f16`,
    /// [`ComponentStorage`](crate::model::storage::ComponentStorage)).
    pub component_storage: String,
    /// Attribution ([`ATTRIBUTION`]).
    pub attribution: String,
    /// Skeletal encodings: every bone's mean local rotation (relative to
    /// the canonical structure, quaternion `[x, y, z, w]`) over the
    /// training instances in their own poses (chordal mean), the typical
    /// pose of the data. The fit starts from it and holds its frozen bones
    /// at it. Absent in files built before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_pose: Option<Vec<[f64; 4]>>,
}

/// Today's date (UTC) as `YYYY-MM-DD`, from the system clock.
pub fn utc_date_today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    utc_date_of_unix_days((secs / 86_400) as i64)
}

/// The civil date (proleptic Gregorian, `YYYY-MM-DD`) of `days` since
/// 1970-01-01.
pub fn utc_date_of_unix_days(days: i64) -> String {
    // Shift the epoch to 0000-03-01 so that leap days end a 400-year era.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}
