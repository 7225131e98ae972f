//! The benchmark's figures over a population: means over people of each
//! person's figures, shares within the ISO allowances per measurement and
//! overall, failures and flips, stage-time medians.
//!
//! "Per-vertex mean" is the mean over the fitted people of each person's mean
//! per-vertex error; "p95" likewise the mean of each person's 95th percentile
//! (the figure the replay fixtures quote per person), with the worst person
//! beside it. Failed replays count in `failures` and in no distance figure;
//! a measurement's share within is over the fitted people.

use super::score::{FitScore, MeasurementScore, PersonScore, Spread, percentile_sorted};
use serde::Serialize;

/// A statistic over people: mean, median, worst (largest), and how many.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct OverPeople {
    /// Mean over people.
    pub mean: f64,
    /// Median person.
    pub median: f64,
    /// Largest value.
    pub worst: f64,
    /// People counted.
    pub n: usize,
}

impl OverPeople {
    /// The statistic of `values` (non-finite values are left out).
    pub fn of(values: impl IntoIterator<Item = f64>) -> OverPeople {
        let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return OverPeople::default();
        }
        v.sort_by(f64::total_cmp);
        OverPeople {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            median: percentile_sorted(&v, 0.5),
            worst: v[v.len() - 1],
            n: v.len(),
        }
    }
}

/// One measurement over the population.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeasurementSummary {
    /// Measurement id.
    pub id: &'static str,
    /// ISO 20685-1 allowance (mm).
    pub allowance_mm: f64,
    /// Share of people within the allowance (0…1).
    pub share_within: f64,
    /// Mean signed error (mm): the bias.
    pub bias_mm: f64,
    /// Mean |error| (mm).
    pub mean_abs_mm: f64,
    /// 95th percentile of |error| (mm).
    pub p95_abs_mm: f64,
    /// People measured.
    pub n: usize,
}

/// A failed replay, for the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FailureSummary {
    /// Person index.
    pub index: usize,
    /// Exit code (1 or 2).
    pub exit_code: u8,
    /// The message.
    pub message: String,
}

/// Medians of the stage times over the fitted people (ms).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TimingSummary {
    /// Making the body and recording the session.
    pub synth_ms: f64,
    /// Merge.
    pub merge_ms: f64,
    /// Fit.
    pub fit_ms: f64,
    /// Measurements.
    pub measure_ms: f64,
    /// Output files.
    pub outputs_ms: f64,
    /// The whole replay.
    pub total_ms: f64,
}

/// Every figure of one benchmark run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// People in the run.
    pub people: usize,
    /// Replays that wrote their outputs.
    pub fitted: usize,
    /// Replays that failed, with their messages.
    pub failures: Vec<FailureSummary>,
    /// Flips (facing error > 45° or per-vertex mean > 100 mm), by index.
    pub flips: Vec<usize>,
    /// Per-person mean per-vertex error, scan pose (mm).
    pub vertex_mean_mm: OverPeople,
    /// Per-person 95th percentile per-vertex error (mm).
    pub vertex_p95_mm: OverPeople,
    /// Per-person mean distance of fitted vertices to the truth's surface (mm).
    pub fit_to_truth_mean_mm: OverPeople,
    /// Per-person mean distance of truth vertices to the fitted surface (mm).
    pub truth_to_fit_mean_mm: OverPeople,
    /// Per-person mean canonical error after rigid alignment, against the
    /// truth in the model's canonical pose (mm).
    pub canonical_mean_mm: OverPeople,
    /// The same against the truth's rest body (mm).
    pub canonical_vs_rest_mean_mm: OverPeople,
    /// |stature error| (mm).
    pub stature_abs_error_mm: OverPeople,
    /// Share of fitted people with |stature error| ≤ 10 mm.
    pub stature_within_10mm: f64,
    /// Share of fitted people with |stature error| ≤ 4 mm.
    pub stature_within_4mm: f64,
    /// |facing error| (degrees).
    pub facing_abs_error_deg: OverPeople,
    /// Share of all (person, measurement) pairs within their allowance
    /// (against the truth's rest body).
    pub share_within: f64,
    /// Per measurement, in definition order.
    pub measurements: Vec<MeasurementSummary>,
    /// The share within against the truth in the model's canonical pose.
    pub share_within_model_canonical: f64,
    /// Per measurement against the truth in the model's canonical pose.
    pub measurements_model_canonical: Vec<MeasurementSummary>,
    /// Per-person mean per-vertex error of the model fit alone (mm).
    pub model_vertex_mean_mm: OverPeople,
    /// Per-person mean canonical error of the model fit alone (mm).
    pub model_canonical_mean_mm: OverPeople,
    /// The model fit's share within (its own measurements).
    pub model_share_within: f64,
    /// The model fit's measurements, per measurement.
    pub model_measurements: Vec<MeasurementSummary>,
    /// Per-person mean distance of the covered body vertices to the truth's
    /// surface (mm).
    pub covered_to_truth_mean_mm: OverPeople,
    /// Per-person share of vertices more than 1 mm worse than the model fit.
    pub worse_than_model_share: OverPeople,
    /// Stage-time medians.
    pub timings: TimingSummary,
}

/// Per measurement (in first-seen order) and overall, the shares within of
/// the measurement list `pick` selects.
fn per_measurement(
    fits: &[&FitScore],
    pick: &dyn Fn(&FitScore) -> &Vec<MeasurementScore>,
) -> (Vec<MeasurementSummary>, f64) {
    let mut ids: Vec<(&'static str, f64)> = Vec::new();
    for f in fits {
        for m in pick(f) {
            if !ids.iter().any(|(id, _)| *id == m.id) {
                ids.push((m.id, m.allowance_mm));
            }
        }
    }
    let rows = ids
        .iter()
        .map(|&(id, allowance_mm)| {
            let errs: Vec<(f64, bool)> = fits
                .iter()
                .flat_map(|f| pick(f).iter().filter(|m| m.id == id))
                .map(|m| (m.error_mm, m.within))
                .collect();
            let n = errs.len();
            let mut abs: Vec<f64> = errs.iter().map(|e| e.0.abs()).collect();
            abs.sort_by(f64::total_cmp);
            MeasurementSummary {
                id,
                allowance_mm,
                share_within: errs.iter().filter(|e| e.1).count() as f64 / n.max(1) as f64,
                bias_mm: errs.iter().map(|e| e.0).sum::<f64>() / n.max(1) as f64,
                mean_abs_mm: abs.iter().sum::<f64>() / n.max(1) as f64,
                p95_abs_mm: percentile_sorted(&abs, 0.95),
                n,
            }
        })
        .collect();
    let pairs: usize = fits.iter().map(|f| pick(f).len()).sum();
    let within: usize = fits
        .iter()
        .map(|f| pick(f).iter().filter(|m| m.within).count())
        .sum();
    (rows, within as f64 / pairs.max(1) as f64)
}

fn median(values: impl IntoIterator<Item = f64>) -> f64 {
    OverPeople::of(values).median
}

/// The summary of `scores` (module docs).
pub fn summarise(scores: &[PersonScore]) -> Summary {
    let fits: Vec<_> = scores.iter().filter_map(|s| s.fit()).collect();
    let failures = scores
        .iter()
        .filter_map(|s| match &s.outcome {
            super::score::Outcome::Failed { exit_code, message } => Some(FailureSummary {
                index: s.person.index,
                exit_code: *exit_code,
                message: message.clone(),
            }),
            super::score::Outcome::Fitted(_) => None,
        })
        .collect();
    let flips = scores
        .iter()
        .filter(|s| s.fit().is_some_and(|f| f.flip))
        .map(|s| s.person.index)
        .collect();
    let over = |f: &dyn Fn(&FitScore) -> f64| OverPeople::of(fits.iter().map(|s| f(s)));
    let spread = |f: &dyn Fn(&FitScore) -> Spread| -> (OverPeople, OverPeople) {
        (
            OverPeople::of(fits.iter().map(|s| f(s).mean_mm)),
            OverPeople::of(fits.iter().map(|s| f(s).p95_mm)),
        )
    };
    let (vertex_mean_mm, vertex_p95_mm) = spread(&|s| s.vertex);
    let share = |pred: &dyn Fn(&FitScore) -> bool| {
        if fits.is_empty() {
            0.0
        } else {
            fits.iter().filter(|s| pred(s)).count() as f64 / fits.len() as f64
        }
    };
    let (measurements, share_within) = per_measurement(&fits, &|f| &f.measurements);
    let (measurements_model_canonical, share_within_model_canonical) =
        per_measurement(&fits, &|f| &f.measurements_model_canonical);
    let (model_measurements, model_share_within) =
        per_measurement(&fits, &|f| &f.model_measurements);
    Summary {
        people: scores.len(),
        fitted: fits.len(),
        failures,
        flips,
        vertex_mean_mm,
        vertex_p95_mm,
        fit_to_truth_mean_mm: spread(&|s| s.fit_to_truth_surface).0,
        truth_to_fit_mean_mm: spread(&|s| s.truth_to_fit_surface).0,
        canonical_mean_mm: spread(&|s| s.canonical).0,
        canonical_vs_rest_mean_mm: spread(&|s| s.canonical_vs_rest).0,
        stature_abs_error_mm: over(&|s| s.stature_error_mm.abs()),
        stature_within_10mm: share(&|s| s.stature_error_mm.abs() <= 10.0),
        stature_within_4mm: share(&|s| s.stature_error_mm.abs() <= 4.0),
        facing_abs_error_deg: over(&|s| s.facing_error_deg.abs()),
        share_within,
        measurements,
        share_within_model_canonical,
        measurements_model_canonical,
        model_vertex_mean_mm: spread(&|s| s.model_vertex).0,
        model_canonical_mean_mm: spread(&|s| s.model_canonical).0,
        model_share_within,
        model_measurements,
        covered_to_truth_mean_mm: spread(&|s| s.covered_to_truth_surface).0,
        worse_than_model_share: over(&|s| s.worse_than_model_share),
        timings: TimingSummary {
            synth_ms: median(scores.iter().map(|s| s.synth_ms)),
            merge_ms: median(fits.iter().map(|f| f.timings.merge_ms)),
            fit_ms: median(fits.iter().map(|f| f.timings.fit_ms)),
            measure_ms: median(fits.iter().map(|f| f.timings.measure_ms)),
            outputs_ms: median(fits.iter().map(|f| f.timings.outputs_ms)),
            total_ms: median(fits.iter().map(|f| f.timings.total_ms)),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn over_people_skips_non_finite_values() {
        let s = OverPeople::of([3.0, f64::NAN, 1.0, 2.0]);
        assert_eq!((s.mean, s.median, s.worst, s.n), (2.0, 2.0, 3.0, 3));
        assert_eq!(OverPeople::of([]), OverPeople::default());
    }
}
