//! How a model file stores its principal components: `f32` (the default)
//! or `f16` (IEEE binary16, half the bytes).
//!
//! The in-memory model always holds exactly the stored values (each
//! component entry rounded to the storage type, then widened to f64), so a
//! model read back from its file is the model that was written, and every
//! figure measured on a built model holds for its file.
//!
//! **Precision of f16.** A component is a unit vector of the feature
//! dimension D (≈ 75,000 for the local encoding), its entries of order
//! 1/√D ≈ 4·10⁻³; binary16 keeps 11 significant bits, a relative rounding
//! error ≤ 2⁻¹¹ ≈ 4.9·10⁻⁴ in its normal range (|x| ≥ 6.1·10⁻⁵) and an
//! absolute one ≤ 3·10⁻⁸ below it. A body β standard deviations from the
//! mean moves by Σ βₖ σₖ eₖ, so the rounding moves it by at most
//! ≈ 4.9·10⁻⁴ of that displacement — well under 0.1 mm for any body the
//! model makes (models/README.md has the measured difference).

use super::file::{ModelFile, ModelFileWriter};
use super::pca::Pca;
use super::statistical::ModelError;
use crate::model::file::Dtype;
use half::f16;

/// The stored element type of `pca_components`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ComponentStorage {
    /// 32-bit floats.
    F32,
    /// 16-bit floats.
    F16,
}

impl ComponentStorage {
    /// The name used in `metadata.model.component_storage` (`f32`, `f16`).
    pub fn name(self) -> &'static str {
        match self {
            ComponentStorage::F32 => "f32",
            ComponentStorage::F16 => "f16",
        }
    }

    /// Parses a storage name (`f32`, `f16`).
    pub fn parse(name: &str) -> Option<ComponentStorage> {
        match name {
            "f32" => Some(ComponentStorage::F32),
            "f16" => Some(ComponentStorage::F16),
            _ => None,
        }
    }

    /// `x` rounded to this storage type (round to nearest even), widened
    /// back to f64.
    pub fn round(self, x: f64) -> f64 {
        match self {
            ComponentStorage::F32 => f64::from(x as f32),
            ComponentStorage::F16 => f16::from_f64(x).to_f64(),
        }
    }

    fn dtype(self) -> Dtype {
        match self {
            ComponentStorage::F32 => Dtype::F32,
            ComponentStorage::F16 => Dtype::F16,
        }
    }
}

/// Adds `pca_components` (shape `[m, d]`) in `storage` to a file being
/// written.
pub(super) fn write_components(
    w: &mut ModelFileWriter,
    pca: &Pca,
    storage: ComponentStorage,
) -> Result<(), ModelError> {
    let (d, m) = (pca.dim(), pca.n_components());
    match storage {
        ComponentStorage::F32 => {
            let c: Vec<f32> = pca.components().iter().map(|&x| x as f32).collect();
            w.add_array("pca_components", &[m, d], &c)?;
        }
        ComponentStorage::F16 => {
            let c: Vec<f16> = pca.components().iter().map(|&x| f16::from_f64(x)).collect();
            w.add_array("pca_components", &[m, d], &c)?;
        }
    }
    Ok(())
}

/// Reads `pca_components` as f64 with its shape, checking that its dtype
/// is the one `metadata.model.component_storage` declares.
pub(super) fn read_components(
    file: &ModelFile,
    declared: &str,
) -> Result<(Vec<usize>, Vec<f64>), ModelError> {
    let path = file.path();
    let storage = ComponentStorage::parse(declared).ok_or_else(|| ModelError::Data {
        file: path.to_path_buf(),
        field: "metadata.model.component_storage".into(),
        reason: format!("`{declared}`, expected `f32` or `f16`"),
    })?;
    let found = file.entry("pca_components")?.dtype;
    if found != storage.dtype() {
        return Err(ModelError::Data {
            file: path.to_path_buf(),
            field: "pca_components.dtype".into(),
            reason: format!(
                "{found}, but metadata.model.component_storage declares {}",
                storage.name()
            ),
        });
    }
    Ok(match storage {
        ComponentStorage::F32 => {
            let a = file.array_f32("pca_components")?;
            (a.shape, a.data.into_iter().map(f64::from).collect())
        }
        ComponentStorage::F16 => {
            let a = file.array_f16("pca_components")?;
            (a.shape, a.data.into_iter().map(f64::from).collect())
        }
    })
}
