//! The PCA in a model file: arrays `pca_mean`, `pca_components` (row i is
//! component i), `pca_variances`, `pca_total_variance` (all f64) and the
//! `pca` metadata (components, instances); reading checks the shapes.

use super::Pca;
use crate::model::file::{ModelFile, ModelFileError, ModelFileWriter};

impl Pca {
    /// Stores the PCA in a model file: arrays `pca_mean` (f64, [D]),
    /// `pca_components` (f64, [M, D]: row i is component i), `pca_variances`
    /// (f64, [M]), `pca_total_variance` (f64, []) and metadata
    /// `pca` = {components, instances}.
    pub fn write_to(&self, writer: &mut ModelFileWriter) -> Result<(), ModelFileError> {
        let (d, m) = (self.dim(), self.n_components());
        writer.add_array("pca_mean", &[d], &self.mean)?;
        writer.add_array("pca_components", &[m, d], &self.components)?;
        writer.add_array("pca_variances", &[m], &self.variances)?;
        // An array, not JSON, so that the value round-trips bit-exactly.
        writer.add_array("pca_total_variance", &[], &[self.total_variance])?;
        writer.set_metadata(
            "pca",
            serde_json::json!({
                "components": m,
                "instances": self.instances,
            }),
        );
        Ok(())
    }

    /// Reads a PCA stored by [`write_to`](Self::write_to), checking shapes.
    pub fn read_from(file: &ModelFile) -> Result<Pca, ModelFileError> {
        let header_err = |field: &str, reason: String| ModelFileError::Header {
            file: file.path().to_path_buf(),
            field: field.to_string(),
            reason,
        };
        let meta = file
            .metadata()
            .get("pca")
            .ok_or_else(|| header_err("metadata.pca", "missing (not a PCA model)".into()))?;
        let instances = meta
            .get("instances")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| header_err("metadata.pca.instances", "expected an integer".into()))?;
        let total_variance = file.array_f64("pca_total_variance")?.data;
        let total_variance = match total_variance[..] {
            [t] => t,
            _ => {
                return Err(header_err(
                    "pca_total_variance.shape",
                    format!("{} values, expected a scalar", total_variance.len()),
                ));
            }
        };
        let mean = file.array_f64("pca_mean")?;
        let comps = file.array_f64("pca_components")?;
        let vars = file.array_f64("pca_variances")?;
        let d = mean.data.len();
        let m = vars.data.len();
        if comps.shape != [m, d] {
            return Err(header_err(
                "pca_components.shape",
                format!("{:?}, expected [{m}, {d}] (variances × mean)", comps.shape),
            ));
        }
        Pca::from_parts(
            mean.data,
            comps.data,
            vars.data,
            total_variance,
            instances as usize,
        )
        .map_err(|e| header_err("pca arrays", e.to_string()))
    }
}
