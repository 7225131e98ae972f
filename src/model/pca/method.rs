//! How a PCA is computed ([`PcaMethod`]): exact through the Gram matrix up
//! to [`GRAM_MAX_INSTANCES`] instances whose `f32` copy fits in
//! [`GRAM_MAX_BYTES`], randomised and streaming above
//! ([`RandomizedOptions`]: oversampling, power iterations, seed); and the
//! fits that dispatch on it.

use super::{GRAM_MAX_BYTES, GRAM_MAX_INSTANCES, InstanceSource, Pca, PcaError};

/// Options of the randomised fitter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RandomizedOptions {
    /// Extra sample directions p beyond the M components (10 is usual).
    pub oversampling: usize,
    /// Power iterations q (each costs two passes; 2 suffices on a decaying spectrum).
    pub power_iterations: usize,
    /// Seed of the Gaussian test matrix.
    pub seed: u64,
}

impl Default for RandomizedOptions {
    fn default() -> Self {
        RandomizedOptions {
            oversampling: 10,
            power_iterations: 2,
            seed: 0,
        }
    }
}

/// How a PCA is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcaMethod {
    /// Exact, through the K × K Gram matrix ([`Pca::fit`]).
    Gram,
    /// Randomised and streaming ([`Pca::fit_randomized`]).
    Randomized(RandomizedOptions),
}

impl PcaMethod {
    /// Gram for at most [`GRAM_MAX_INSTANCES`] instances whose `f32` copy
    /// fits in [`GRAM_MAX_BYTES`]; randomised (default options, `seed`) above.
    pub fn choose(instances: usize, dim: usize, seed: u64) -> PcaMethod {
        let bytes = instances.checked_mul(dim).and_then(|n| n.checked_mul(4));
        if instances <= GRAM_MAX_INSTANCES && bytes.is_some_and(|b| b <= GRAM_MAX_BYTES) {
            PcaMethod::Gram
        } else {
            PcaMethod::Randomized(RandomizedOptions {
                seed,
                ..RandomizedOptions::default()
            })
        }
    }
}

impl Pca {
    /// Fits with `method`.
    pub fn fit_with<S: InstanceSource + ?Sized>(
        source: &mut S,
        max_components: usize,
        method: PcaMethod,
    ) -> Result<Pca, PcaError> {
        match method {
            PcaMethod::Gram => Pca::fit(source, max_components),
            PcaMethod::Randomized(o) => Pca::fit_randomized(
                source,
                max_components,
                o.oversampling,
                o.power_iterations,
                o.seed,
            ),
        }
    }

    /// Fits with the method [`PcaMethod::choose`] picks for the source's
    /// size, and returns which it was.
    pub fn fit_auto<S: InstanceSource + ?Sized>(
        source: &mut S,
        max_components: usize,
        seed: u64,
    ) -> Result<(Pca, PcaMethod), PcaError> {
        let method = PcaMethod::choose(source.len(), source.dim(), seed);
        Ok((Pca::fit_with(source, max_components, method)?, method))
    }
}
