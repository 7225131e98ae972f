//! Generalization (paper §3.2, Fig. 5): k-fold cross-validation. The
//! instances are split into k random folds (seeded); for each fold a PCA is
//! built on the other k − 1 folds and every held-out instance is projected
//! and reconstructed with M = 1…max eigenvectors. The error is the mean
//! per-vertex distance (mm) in world space between the input and the
//! reconstruction *in the input's own pose*: global and local features are
//! decoded into the input's own bone frames (`PoseTarget::Frames` of its
//! encoded pose), SCAPE through its Poisson reconstruction with the input's
//! part rotations and centroid, vertex features are positions already.
//! Each instance is held out exactly once; the curve is the mean over all
//! instances.
//!
//! SCAPE is evaluated in both feature variants ([`ScapeFeatures`]): two
//! curves, `scape` (ours, part-relative gradients) and `scape-polar` (the
//! paper's ref [15]: the polar stretch only).

use super::context::{EncodedInstance, EncodingKind, EvalContext};
use super::data::Dataset;
use super::output::{Csv, cell};
use super::plot::{Chart, Mark, Series};
use super::{EvalError, Progress, bad, mean_distance_mm};
use crate::model::pca::{InMemorySource, Pca};
use crate::model::scape::ScapeFeatures;
use glam::Vec3;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The eigenvector count at which the paper compares the encodings.
pub const REFERENCE_COMPONENTS: usize = 10;

/// Options of [`generalization`].
#[derive(Debug, Clone, PartialEq)]
pub struct GeneralizationOptions {
    /// Number of folds (the paper: 3).
    pub folds: usize,
    /// Largest eigenvector count (capped by what each fold's PCA has:
    /// training size − 1).
    pub max_components: usize,
    /// Seed of the fold split.
    pub seed: u64,
    /// Which encodings (default: all four; SCAPE gives one curve per
    /// [`ScapeFeatures`] variant).
    pub encodings: Vec<EncodingKind>,
}

impl Default for GeneralizationOptions {
    fn default() -> Self {
        GeneralizationOptions {
            folds: 3,
            max_components: 60,
            seed: 0,
            encodings: EncodingKind::ALL.to_vec(),
        }
    }
}

/// One encoding's error curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// The encoding.
    pub encoding: EncodingKind,
    /// SCAPE's feature variant (`None` for the other encodings).
    #[serde(default)]
    pub scape_features: Option<ScapeFeatures>,
    /// `errors_mm[m − 1]`: mean per-vertex error (mm) with m eigenvectors,
    /// over every held-out instance.
    pub errors_mm: Vec<f64>,
    /// Mean per-vertex error (mm) with the mean alone (M = 0).
    pub mean_only_mm: f64,
    /// Feature length.
    pub dim: usize,
}

impl Curve {
    /// The curve's name: the encoding's, `scape-polar` for SCAPE's
    /// [`ScapeFeatures::PolarStretch`] variant.
    pub fn label(&self) -> &'static str {
        curve_label(self.encoding, self.scape_features)
    }
}

/// `kind`'s name, `scape-polar` for SCAPE's polar-stretch variant (the
/// label of a [`Curve`] or a [`Reach`]).
pub fn curve_name(kind: EncodingKind, scape: Option<ScapeFeatures>) -> &'static str {
    curve_label(kind, scape)
}

fn curve_label(kind: EncodingKind, scape: Option<ScapeFeatures>) -> &'static str {
    match (kind, scape) {
        (EncodingKind::Scape, Some(ScapeFeatures::PolarStretch)) => "scape-polar",
        (k, _) => k.name(),
    }
}

/// Where a curve reaches a reference error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reach {
    /// The encoding whose curve is searched.
    pub encoding: EncodingKind,
    /// Its SCAPE feature variant (`None` for the vertex model).
    #[serde(default)]
    pub scape_features: Option<ScapeFeatures>,
    /// The reference encoding.
    pub reference: EncodingKind,
    /// The reference error (mm): the reference curve at
    /// [`GeneralizationReport::reference_components`].
    pub reference_mm: f64,
    /// The smallest M whose error is ≤ the reference (`None`: not within
    /// the curve).
    pub components: Option<usize>,
}

/// The result of [`generalization`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralizationReport {
    /// Where the instances came from.
    pub data: String,
    /// Instance count.
    pub instances: usize,
    /// Seed of the split.
    pub seed: u64,
    /// The folds (instance indices).
    pub folds: Vec<Vec<usize>>,
    /// Curve length: the largest M every fold's PCA has.
    pub max_components: usize,
    /// The M of the comparison: 10, or `max_components` when smaller.
    pub reference_components: usize,
    /// One curve per encoding.
    pub curves: Vec<Curve>,
    /// At how many eigenvectors vertex and SCAPE reach each skeletal
    /// encoding's error at `reference_components`.
    pub reach: Vec<Reach>,
    /// Wall time (s).
    pub seconds: f64,
}

impl GeneralizationReport {
    /// The curve of `kind`, if it was evaluated (SCAPE: the default
    /// [`ScapeFeatures::PartRelative`] variant).
    pub fn curve(&self, kind: EncodingKind) -> Option<&Curve> {
        self.curves.iter().find(|c| {
            c.encoding == kind && c.scape_features.unwrap_or_default() == ScapeFeatures::default()
        })
    }

    /// The curve called `label` ([`Curve::label`]: `vertex`, `global`,
    /// `local`, `scape`, `scape-polar`).
    pub fn curve_labelled(&self, label: &str) -> Option<&Curve> {
        self.curves.iter().find(|c| c.label() == label)
    }

    /// Error (mm) of `kind` with `m` eigenvectors (1-based).
    pub fn error_at(&self, kind: EncodingKind, m: usize) -> Option<f64> {
        self.curve(kind)?.errors_mm.get(m.checked_sub(1)?).copied()
    }

    /// Error (mm) of the curve called `label` with `m` eigenvectors.
    pub fn error_at_labelled(&self, label: &str, m: usize) -> Option<f64> {
        self.curve_labelled(label)?
            .errors_mm
            .get(m.checked_sub(1)?)
            .copied()
    }

    /// The table: `components` then one `<encoding>_mm` column per curve.
    pub fn to_csv(&self) -> Csv {
        let mut header = vec!["components".to_string()];
        header.extend(self.curves.iter().map(|c| format!("{}_mm", c.label())));
        let mut csv = Csv {
            header,
            rows: Vec::new(),
        };
        for m in 0..=self.max_components {
            let mut row = vec![m.to_string()];
            for c in &self.curves {
                let e = if m == 0 {
                    c.mean_only_mm
                } else {
                    c.errors_mm.get(m - 1).copied().unwrap_or(f64::NAN)
                };
                row.push(cell(e));
            }
            csv.push(row);
        }
        csv
    }

    /// The plot: error (mm) against eigenvectors, one line per encoding.
    pub fn chart(&self) -> Chart {
        Chart {
            title: format!(
                "Generalization: {} instances, {}-fold cross-validation",
                self.instances,
                self.folds.len()
            ),
            x_label: "eigenvectors".into(),
            y_label: "mean per-vertex error (mm)".into(),
            series: self
                .curves
                .iter()
                .enumerate()
                .map(|(i, c)| Series {
                    name: c.label().into(),
                    points: c
                        .errors_mm
                        .iter()
                        .enumerate()
                        .map(|(m, &e)| ((m + 1) as f64, e))
                        .collect(),
                    mark: Mark::LinePoints,
                    color: i,
                    radius: 2,
                })
                .collect(),
        }
    }
}

/// Splits `0..n` into `k` random folds (seeded): a shuffled order dealt
/// round-robin, so fold sizes differ by at most one; each fold sorted.
pub fn make_folds(n: usize, k: usize, seed: u64) -> Result<Vec<Vec<usize>>, EvalError> {
    if k < 2 || n < 2 * k {
        return Err(bad(
            "options",
            "folds",
            format!("{k} folds of {n} instances: expected at least 2 folds of 2 instances each"),
        ));
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let mut folds = vec![Vec::new(); k];
    for (i, idx) in order.into_iter().enumerate() {
        folds[i % k].push(idx);
    }
    folds.iter_mut().for_each(|f| f.sort_unstable());
    Ok(folds)
}

/// Encodes every body with `kind` (in parallel; SCAPE: part-relative).
pub fn encode_all(
    ctx: &EvalContext,
    kind: EncodingKind,
    bodies: &[Vec<Vec3>],
) -> Result<Vec<EncodedInstance>, EvalError> {
    bodies.par_iter().map(|b| ctx.encode(kind, b)).collect()
}

/// Encodes every body with SCAPE in feature variant `features` (in
/// parallel).
pub fn encode_all_scape(
    ctx: &EvalContext,
    features: ScapeFeatures,
    bodies: &[Vec<Vec3>],
) -> Result<Vec<EncodedInstance>, EvalError> {
    bodies
        .par_iter()
        .map(|b| ctx.encode_scape(features, b))
        .collect()
}

/// A PCA (exact, Gram) of the encoded instances `rows`.
pub fn fit_pca(
    encoded: &[EncodedInstance],
    rows: &[usize],
    max_components: usize,
) -> Result<Pca, EvalError> {
    let data: Vec<&[f64]> = rows
        .iter()
        .filter_map(|&i| encoded.get(i).map(|e| e.features.as_slice()))
        .collect();
    let mut source = InMemorySource::from_rows_f64(&data)?;
    Ok(Pca::fit(&mut source, max_components)?)
}

/// Per instance of `rows`: the error (mm) of its reconstruction with
/// M = 0…`max_m` eigenvectors of `pca`, decoded in its own pose (module
/// docs) and compared with `bodies[i]`. Returns `errors[row][m]`.
pub fn projection_errors_mm(
    ctx: &EvalContext,
    kind: EncodingKind,
    pca: &Pca,
    encoded: &[EncodedInstance],
    bodies: &[Vec<Vec3>],
    rows: &[usize],
    max_m: usize,
) -> Result<Vec<Vec<f64>>, EvalError> {
    let max_m = max_m.min(pca.n_components());
    rows.par_iter()
        .map(|&i| {
            let (Some(own), Some(body)) = (encoded.get(i), bodies.get(i)) else {
                return Err(bad(
                    "generalization",
                    "rows",
                    format!("index {i} out of range"),
                ));
            };
            let chi = pca.project(&own.features)?;
            let mut x = pca.mean().to_vec();
            let mut errors = Vec::with_capacity(max_m + 1);
            for m in 0..=max_m {
                if m > 0 {
                    let c = chi[m - 1];
                    for (xj, e) in x.iter_mut().zip(pca.component(m - 1)) {
                        *xj += c * e;
                    }
                }
                let mesh = ctx.decode_own_pose(kind, &x, own)?;
                errors.push(mean_distance_mm(&mesh, body));
            }
            Ok(errors)
        })
        .collect()
}

/// Runs the cross-validation (module docs) on `data`.
pub fn generalization(
    ctx: &EvalContext,
    data: &Dataset,
    options: &GeneralizationOptions,
    progress: Progress<'_>,
) -> Result<GeneralizationReport, EvalError> {
    let t0 = std::time::Instant::now();
    let n = data.len();
    let folds = make_folds(n, options.folds, options.seed)?;
    if options.max_components == 0 {
        return Err(bad("options", "max_components", "expected at least 1"));
    }
    let smallest_train = folds.iter().map(|f| n - f.len()).min().unwrap_or(0);
    let max_m = options.max_components.min(smallest_train.saturating_sub(1));
    let mut curves = Vec::new();
    let runs: Vec<(EncodingKind, Option<ScapeFeatures>)> = options
        .encodings
        .iter()
        .flat_map(|&kind| match kind {
            EncodingKind::Scape => ScapeFeatures::ALL
                .iter()
                .map(|&f| (kind, Some(f)))
                .collect(),
            _ => vec![(kind, None)],
        })
        .collect();
    for (kind, scape_features) in runs {
        let t = std::time::Instant::now();
        let label = curve_label(kind, scape_features);
        let encoded = match scape_features {
            Some(f) => encode_all_scape(ctx, f, &data.bodies)?,
            None => encode_all(ctx, kind, &data.bodies)?,
        };
        let mut sums = vec![0.0; max_m + 1];
        let mut counted = 0usize;
        for (f, test) in folds.iter().enumerate() {
            let train: Vec<usize> = (0..n).filter(|i| test.binary_search(i).is_err()).collect();
            let pca = fit_pca(&encoded, &train, max_m)?;
            if pca.n_components() < max_m {
                return Err(bad(
                    data.source.clone(),
                    format!("fold {f}"),
                    format!(
                        "the {label} PCA of {} instances has only {} components (rank-deficient data), expected {max_m}",
                        train.len(),
                        pca.n_components()
                    ),
                ));
            }
            let errs = projection_errors_mm(ctx, kind, &pca, &encoded, &data.bodies, test, max_m)?;
            for e in &errs {
                for (s, v) in sums.iter_mut().zip(e) {
                    *s += v;
                }
            }
            counted += errs.len();
            progress(&format!(
                "eval generalization: {label} fold {}/{} done ({:.1} s)",
                f + 1,
                folds.len(),
                t.elapsed().as_secs_f64()
            ));
        }
        let mean: Vec<f64> = sums.iter().map(|s| s / counted.max(1) as f64).collect();
        curves.push(Curve {
            encoding: kind,
            scape_features,
            mean_only_mm: mean[0],
            errors_mm: mean[1..].to_vec(),
            dim: ctx.dim(kind),
        });
    }
    let reference_components = REFERENCE_COMPONENTS.min(max_m);
    let mut report = GeneralizationReport {
        data: data.source.clone(),
        instances: n,
        seed: options.seed,
        folds,
        max_components: max_m,
        reference_components,
        curves,
        reach: Vec::new(),
        seconds: 0.0,
    };
    for reference in [EncodingKind::Global, EncodingKind::Local] {
        let Some(reference_mm) = report.error_at(reference, reference_components) else {
            continue;
        };
        let mut reaches = Vec::new();
        for c in report
            .curves
            .iter()
            .filter(|c| matches!(c.encoding, EncodingKind::Vertex | EncodingKind::Scape))
        {
            let components = c
                .errors_mm
                .iter()
                .position(|&e| e <= reference_mm)
                .map(|i| i + 1);
            reaches.push(Reach {
                encoding: c.encoding,
                scape_features: c.scape_features,
                reference,
                reference_mm,
                components,
            });
        }
        report.reach.extend(reaches);
    }
    report.seconds = t0.elapsed().as_secs_f64();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folds_are_disjoint_cover_and_are_seeded() {
        let f = make_folds(10, 3, 7).unwrap();
        let mut all: Vec<usize> = f.concat();
        all.sort_unstable();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
        let sizes: Vec<usize> = f.iter().map(Vec::len).collect();
        assert_eq!(sizes, vec![4, 3, 3]);
        assert_eq!(f, make_folds(10, 3, 7).unwrap());
        assert_ne!(f, make_folds(10, 3, 8).unwrap());
        let err = make_folds(5, 3, 0).unwrap_err().to_string();
        assert!(
            err.contains("folds") && err.contains("5 instances"),
            "{err}"
        );
    }
}
