//! A fitted PCA used: rebuilt from stored parts (checked), its mean,
//! components and variances (units of the features, variances in units²),
//! synthesis x = μ + Σ χ_i e_i, projection χ = Eᵀ(x − μ), and the
//! standard-deviation units β = χ / √variance.

use super::{Pca, PcaError};

impl Pca {
    /// Rebuilds a PCA from stored parts (e.g. a model file): `mean` (D),
    /// `components` (D × M column-major), `variances` (M, non-increasing,
    /// ≥ 0), `total_variance` (≥ Σ variances up to rounding), `instances` (K).
    pub fn from_parts(
        mean: Vec<f64>,
        components: Vec<f64>,
        variances: Vec<f64>,
        total_variance: f64,
        instances: usize,
    ) -> Result<Pca, PcaError> {
        let bad = |field, reason: String| Err(PcaError::BadParts { field, reason });
        let d = mean.len();
        if d == 0 {
            return bad("mean", "is empty".into());
        }
        if Some(components.len()) != variances.len().checked_mul(d) {
            return bad(
                "components",
                format!(
                    "has {} values, expected dimension {d} × {} components",
                    components.len(),
                    variances.len()
                ),
            );
        }
        for (field, v) in [
            ("mean", &mean),
            ("components", &components),
            ("variances", &variances),
        ] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return bad(field, format!("value {i} is {} (expected finite)", v[i]));
            }
        }
        if variances.iter().any(|&v| v < 0.0) || variances.windows(2).any(|w| w[1] > w[0]) {
            return bad(
                "variances",
                "must be non-negative and non-increasing".into(),
            );
        }
        if !(total_variance.is_finite() && total_variance >= 0.0) {
            return bad("total_variance", format!("{total_variance} (expected ≥ 0)"));
        }
        Ok(Pca {
            mean,
            components,
            variances,
            total_variance,
            instances,
        })
    }

    /// Feature dimension D.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }
    /// Number of components M.
    pub fn n_components(&self) -> usize {
        self.variances.len()
    }
    /// Instances the model was built from (K).
    pub fn instances(&self) -> usize {
        self.instances
    }
    /// The mean μ (D).
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }
    /// Component i (D values, unit length). Panics if `i ≥ M` (caller's bug).
    pub fn component(&self, i: usize) -> &[f64] {
        &self.components[i * self.dim()..(i + 1) * self.dim()]
    }
    /// All components, D × M column-major.
    pub fn components(&self) -> &[f64] {
        &self.components
    }
    /// Variance along each component (units²), non-increasing.
    pub fn variances(&self) -> &[f64] {
        &self.variances
    }
    /// Standard deviation along each component (units).
    pub fn std_devs(&self) -> Vec<f64> {
        self.variances.iter().map(|v| v.sqrt()).collect()
    }
    /// Total variance of the data (trace of the sample covariance, units²).
    pub fn total_variance(&self) -> f64 {
        self.total_variance
    }
    /// Each component's variance / the total variance.
    pub fn explained_variance_ratio(&self) -> Vec<f64> {
        self.variances
            .iter()
            .map(|v| {
                if self.total_variance > 0.0 {
                    v / self.total_variance
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// x = μ + Σ χ_i e_i. `coeffs` may be shorter than M (missing χ are 0).
    pub fn synthesize(&self, coeffs: &[f64]) -> Result<Vec<f64>, PcaError> {
        if coeffs.len() > self.n_components() {
            return Err(PcaError::Length {
                what: "synthesis coefficients (at most the component count)",
                expected: self.n_components(),
                found: coeffs.len(),
            });
        }
        let mut x = self.mean.clone();
        for (i, &c) in coeffs.iter().enumerate() {
            for (xj, &e) in x.iter_mut().zip(self.component(i)) {
                *xj += c * e;
            }
        }
        Ok(x)
    }

    /// χ = Eᵀ (x − μ) (M coefficients, units).
    pub fn project(&self, x: &[f64]) -> Result<Vec<f64>, PcaError> {
        if x.len() != self.dim() {
            return Err(PcaError::Length {
                what: "projected instance",
                expected: self.dim(),
                found: x.len(),
            });
        }
        Ok((0..self.n_components())
            .map(|i| {
                self.component(i)
                    .iter()
                    .zip(x.iter().zip(&self.mean))
                    .map(|(e, (xj, m))| e * (xj - m))
                    .sum()
            })
            .collect())
    }

    /// χ → β = χ / √variance (standard deviations). Components of zero
    /// variance give β = 0.
    pub fn to_std_units(&self, chi: &[f64]) -> Vec<f64> {
        chi.iter()
            .zip(&self.variances)
            .map(|(c, v)| if *v > 0.0 { c / v.sqrt() } else { 0.0 })
            .collect()
    }

    /// β (standard deviations) → χ = β √variance.
    pub fn from_std_units(&self, beta: &[f64]) -> Vec<f64> {
        beta.iter()
            .zip(&self.variances)
            .map(|(b, v)| b * v.sqrt())
            .collect()
    }

    /// Synthesis from coefficients in standard deviations β.
    pub fn synthesize_std(&self, beta: &[f64]) -> Result<Vec<f64>, PcaError> {
        if beta.len() > self.n_components() {
            return Err(PcaError::Length {
                what: "synthesis coefficients in standard deviations",
                expected: self.n_components(),
                found: beta.len(),
            });
        }
        self.synthesize(&self.from_std_units(beta))
    }

    /// Projection to coefficients in standard deviations β.
    pub fn project_std(&self, x: &[f64]) -> Result<Vec<f64>, PcaError> {
        Ok(self.to_std_units(&self.project(x)?))
    }
}
