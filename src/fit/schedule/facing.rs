//! The facing trials' starts, and the fits tried again from other facings
//! when the kept one fails its self-check ([`crate::fit::check`]) or when
//! nothing in the scan says which way the customer faces.
//!
//! **Retries.** After the first fit, while fewer than
//! [`CheckOptions::retries`] further fits have run:
//!
//! - when no fit so far passes every check, the next start is the
//!   best-scored facing trial at least [`RETRY_APART_DEG`] from every facing
//!   fitted so far, else the first fit's half turn;
//! - when the first fit passes but the facing is in doubt, a rival facing is
//!   fitted too: with no reliable feet (none, or pointing more than
//!   [`FEET_UNRELIABLE_DEG`] apart), the best trial at least 90° from the
//!   kept one that scored within [`CheckOptions::rival_margin`] of it (a
//!   back and a front the trials could not tell apart); and with feet that
//!   only roughly agree (more than [`FEET_AGREEMENT_DEG`] apart) from fewer
//!   than [`FEET_FIRM_POINTS`] points, or a fit
//!   holding less than [`CheckOptions::rival_inliers`] of the scan within
//!   the inlier distance, else the kept facing's half turn (a foot of a few
//!   dozen noisy points can point backwards: at 160×120 with a camera
//!   capped, feet 46° apart pointed 139° from the truth and the fit from
//!   them passed every check back to front, 541 mm per vertex).
//!
//! Of the fits that pass every check the one with the lowest
//! [`fit_score`] is kept, provided it scores within
//! [`CheckOptions::keep_margin`] of the lowest score of every fit tried
//! (a retry that passes while explaining the scan much worse than a failed
//! fit is a wrong facing more often than the body: at 160×120, 67 % worse
//! and back to front, 463 mm per vertex); otherwise, or when none passes,
//! the lowest-scoring one is returned failed ([`crate::fit::fit_body_inspect`], so the caller can show
//! the operator what was found) and [`crate::fit::fit_body`] refuses it
//! ([`FitError::Rejected`]).

use super::options::FitOptions;
use super::result::{Attempt, AttemptCause, FitResult, fit_score};
use crate::fit::check::CheckOptions;
use crate::fit::error::FitError;
use crate::fit::evidence::FeetEvidence;
pub use crate::fit::evidence::wrap_deg;
use crate::fit::evidence::{FEET_AGREEMENT_DEG, FEET_FIRM_POINTS, FEET_UNRELIABLE_DEG};

/// A retry starts at least this far (degrees) from every facing fitted.
pub const RETRY_APART_DEG: f64 = 60.0;

/// The facing trials' starts (degrees about +Y): around the feet's
/// evidence ± `spread`, ± 2 × `spread` when the feet disagree by more than
/// [`FEET_AGREEMENT_DEG`]; feet that point apart by more than
/// [`FEET_UNRELIABLE_DEG`] are no evidence of the exact facing (at 160×120 a
/// foot is a few dozen noisy points) and the trials fan out ± 2 × `spread`
/// around the booth's front (0°), which the customer is asked to face, plus
/// 180° ± `spread` when their sum still points more than 90° from the front;
/// `fallback` without evidence.
pub(super) fn facing_trials(
    evidence: Option<&FeetEvidence>,
    spread: f64,
    fallback: &[f64],
    front: f64,
) -> Vec<f64> {
    let fan =
        |centre: f64, ks: &[f64]| -> Vec<f64> { ks.iter().map(|k| centre + k * spread).collect() };
    match evidence {
        Some(e) if e.disagreement_deg <= FEET_AGREEMENT_DEG => fan(e.yaw_deg, &[-1.0, 0.0, 1.0]),
        Some(e) if e.disagreement_deg <= FEET_UNRELIABLE_DEG => {
            fan(e.yaw_deg, &[-2.0, -1.0, 0.0, 1.0, 2.0])
        }
        // Unreliable feet that still point backwards add the half-turn fan:
        // a customer with the back to the booth's front is fitted facing
        // the way they stand when the energy says so.
        Some(e) if wrap_deg(e.yaw_deg - front).abs() > 90.0 => {
            let mut trials = fan(front, &[-2.0, -1.0, 0.0, 1.0, 2.0]);
            trials.extend(fan(front + 180.0, &[-1.0, 0.0, 1.0]));
            trials
        }
        Some(_) => fan(front, &[-2.0, -1.0, 0.0, 1.0, 2.0]),
        None => fallback.iter().map(|f| f + front).collect(),
    }
}

/// Feet that say which way the customer faces.
fn reliable(feet: Option<&FeetEvidence>) -> bool {
    feet.is_some_and(|f| f.disagreement_deg <= FEET_UNRELIABLE_DEG)
}

/// What the retry rule looks at of the fits so far.
struct Tried<'a> {
    /// The first fit's facing trials `(degrees, score)`.
    scores: &'a [(f64, f64)],
    /// The first fit's feet evidence.
    feet: Option<&'a FeetEvidence>,
    /// Each fit's start facing and whether it passed every check.
    fits: Vec<(f64, bool)>,
    /// The first fit's inlier fraction.
    inliers: f64,
}

/// The next start, or `None` (module docs).
fn next_start(t: &Tried<'_>, checks: &CheckOptions) -> Option<(f64, AttemptCause)> {
    let &(first, _) = t.fits.first()?;
    let apart = |f: f64, deg: f64| t.fits.iter().all(|&(g, _)| wrap_deg(f - g).abs() >= deg);
    let mut by_score = t.scores.to_vec();
    by_score.sort_by(|a, b| a.1.total_cmp(&b.1));
    if !t.fits.iter().any(|&(_, passed)| passed) {
        return by_score
            .iter()
            .map(|&(f, _)| f)
            .chain(std::iter::once(first + 180.0))
            .find(|&f| apart(f, RETRY_APART_DEG))
            .map(|f| (f, AttemptCause::FailedCheck));
    }
    if t.fits.len() > 1 {
        return None;
    }
    let rough = t
        .feet
        .is_some_and(|f| f.disagreement_deg > FEET_AGREEMENT_DEG && f.points < FEET_FIRM_POINTS);
    let poor = t.inliers < checks.rival_inliers;
    if reliable(t.feet) && !rough && !poor {
        return None;
    }
    let kept = t
        .scores
        .iter()
        .find(|(f, _)| *f == first)
        .map_or(f64::INFINITY, |(_, s)| *s);
    let close = by_score
        .iter()
        .find(|&&(f, s)| apart(f, 90.0) && s <= (1.0 + checks.rival_margin) * kept)
        .map(|&(f, _)| f);
    let half_turn = (rough || poor).then_some(first + 180.0);
    close.or(half_turn).map(|f| (f, AttemptCause::RivalFacing))
}

/// The facing trial's score at a fit's own start facing.
fn trial_score(fit: &FitResult) -> Option<f64> {
    fit.facing_scores
        .iter()
        .find(|(f, _)| *f == fit.facing_deg)
        .map(|&(_, s)| s)
}

/// Runs the retries after `first` (module docs); `run(facing)` fits from
/// one start facing.
pub(super) fn with_retries(
    first: FitResult,
    options: &FitOptions,
    run: impl Fn(f64) -> Result<FitResult, FitError>,
) -> Result<FitResult, FitError> {
    let mut causes = vec![AttemptCause::First];
    let mut tried = vec![first];
    while tried.len() <= options.checks.retries {
        let state = Tried {
            scores: &tried[0].facing_scores,
            feet: tried[0].facing_evidence.as_ref(),
            fits: tried
                .iter()
                .map(|t| (t.facing_deg, t.checks.passed))
                .collect(),
            inliers: tried[0].residuals.inlier_fraction,
        };
        let Some((facing, cause)) = next_start(&state, &options.checks) else {
            break;
        };
        tried.push(run(facing)?);
        causes.push(cause);
    }
    let scored: Vec<(f64, bool)> = tried
        .iter()
        .map(|t| (fit_score(t), t.checks.passed))
        .collect();
    let (kept, passed) = keep(&scored, options.checks.keep_margin);
    let attempts: Vec<Attempt> = tried
        .iter()
        .zip(&causes)
        .enumerate()
        .map(|(i, (t, &cause))| Attempt {
            facing_deg: t.facing_deg,
            cause,
            score: fit_score(t),
            failed: t.checks.failed_ids(),
            kept: i == kept,
            time_ms: t.total_ms,
            trial_score: trial_score(t),
        })
        .collect();
    let total_ms: f64 = attempts.iter().map(|a| a.time_ms).sum();
    let (facing_scores, facing_evidence) =
        (tried[0].facing_scores.clone(), tried[0].facing_evidence);
    let mut fit = tried.swap_remove(kept);
    fit.facing_scores = facing_scores;
    fit.facing_evidence = facing_evidence;
    fit.attempts = attempts;
    fit.total_ms = total_ms;
    debug_assert_eq!(passed, fit.checks.passed);
    Ok(fit)
}

/// Which of the fits `(score, passed)` is kept, and whether it passed: the
/// lowest-scoring passing fit when it scores within `margin` of the lowest
/// score of all, else the lowest-scoring fit, failed (module docs).
fn keep(scored: &[(f64, bool)], margin: f64) -> (usize, bool) {
    let pick = |pass_only: bool| {
        scored
            .iter()
            .enumerate()
            .filter(|(_, s)| !pass_only || s.1)
            .min_by(|a, b| a.1.0.total_cmp(&b.1.0))
            .map(|(i, _)| i)
    };
    let best = pick(false).unwrap_or(0);
    let best_score = scored.get(best).map_or(f64::NAN, |s| s.0);
    match pick(true) {
        Some(i) if scored[i].0 <= (1.0 + margin) * best_score => (i, true),
        _ => (best, false),
    }
}

/// `fit` when it passed every check, else [`FitError::Rejected`] naming the
/// failed checks.
pub(super) fn accept(fit: FitResult) -> Result<FitResult, FitError> {
    if fit.checks.passed {
        Ok(fit)
    } else {
        Err(FitError::Rejected {
            reason: fit.checks.failures(),
            attempts: fit.attempts.len().max(1),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retries_start_from_the_next_distinct_facing_and_rivals_only_without_feet() {
        let o = CheckOptions::default();
        let scores = [
            (0.0, 0.0020),
            (90.0, 0.0022),
            (180.0, 0.0021),
            (270.0, 0.0030),
        ];
        let at = |fits: Vec<(f64, bool)>, feet: Option<&FeetEvidence>| {
            next_start(
                &Tried {
                    scores: &scores,
                    feet,
                    fits,
                    inliers: 0.95,
                },
                &o,
            )
        };
        // The first fit (0°) failed: the next best trial far from it.
        assert_eq!(
            at(vec![(0.0, false)], None),
            Some((180.0, AttemptCause::FailedCheck))
        );
        assert_eq!(
            at(vec![(0.0, false), (180.0, false)], None),
            Some((90.0, AttemptCause::FailedCheck))
        );
        // Trials fanned around one facing: the half turn.
        let fan = [(-25.0, 0.002), (0.0, 0.001), (25.0, 0.002)];
        let t = Tried {
            scores: &fan,
            feet: None,
            fits: vec![(0.0, false)],
            inliers: 0.95,
        };
        assert_eq!(next_start(&t, &o), Some((180.0, AttemptCause::FailedCheck)));
        // Passed without feet: the 180° trial scored within 10 % of 0°, a rival.
        assert_eq!(
            at(vec![(0.0, true)], None),
            Some((180.0, AttemptCause::RivalFacing))
        );
        // With reliable feet, or once the rival ran, nothing more.
        let feet = FeetEvidence {
            yaw_deg: 3.0,
            disagreement_deg: 20.0,
            offset_m: 0.1,
            points: 300,
        };
        assert_eq!(at(vec![(0.0, true)], Some(&feet)), None);
        assert_eq!(at(vec![(0.0, true), (180.0, false)], None), None);
        // A clear winner has no rival.
        let clear = [(0.0, 0.0020), (180.0, 0.0030)];
        let mut t = Tried {
            scores: &clear,
            feet: None,
            fits: vec![(0.0, true)],
            inliers: 0.95,
        };
        assert_eq!(next_start(&t, &o), None);
        // ... unless the fit holds little of the scan: its half turn.
        t.inliers = 0.5;
        assert_eq!(next_start(&t, &o), Some((180.0, AttemptCause::RivalFacing)));
        // Feet that only roughly agree (46° apart) point the trials one way;
        // the half turn is fitted too.
        let rough = FeetEvidence {
            yaw_deg: -131.0,
            disagreement_deg: 46.0,
            offset_m: 0.2,
            points: 219,
        };
        let fan = [(-156.0, 0.00210), (-131.0, 0.00203), (-106.0, 0.00202)];
        let t = Tried {
            scores: &fan,
            feet: Some(&rough),
            fits: vec![(-106.0, true)],
            inliers: 0.9,
        };
        assert_eq!(next_start(&t, &o), Some((74.0, AttemptCause::RivalFacing)));
        // The same splay from thousands of points (a natural stance at
        // 640×480: the demo's feet are 47° apart from 5,777 points) is no
        // doubt.
        let splayed = FeetEvidence {
            points: FEET_FIRM_POINTS,
            ..rough
        };
        let t = Tried {
            feet: Some(&splayed),
            ..t
        };
        assert_eq!(next_start(&t, &o), None);
    }

    #[test]
    fn a_passing_fit_far_worse_than_a_failed_one_is_not_kept() {
        // The passing retry scores best, or within 25 % of the failed
        // first fit: kept.
        assert_eq!(keep(&[(0.030, false), (0.020, true)], 0.25), (1, true));
        assert_eq!(keep(&[(0.020, false), (0.024, true)], 0.25), (1, true));
        // 67 % worse (a back-to-front retry at 160×120): the failed first
        // fit is returned, to be refused.
        assert_eq!(keep(&[(0.025, false), (0.042, true)], 0.25), (0, false));
        // The lowest-scoring passing fit of several; none passing.
        assert_eq!(
            keep(&[(0.012, true), (0.011, true), (0.010, false)], 0.25),
            (1, true)
        );
        assert_eq!(keep(&[(0.03, false), (0.02, false)], 0.25), (1, false));
    }

    #[test]
    fn facing_trials_follow_reliable_feet_and_the_front_otherwise() {
        let feet = |yaw_deg: f64, disagreement_deg: f64| FeetEvidence {
            yaw_deg,
            disagreement_deg,
            offset_m: 0.1,
            points: 300,
        };
        let fallback = [0.0, 90.0, 180.0, 270.0];
        assert_eq!(
            facing_trials(Some(&feet(170.0, 10.0)), 25.0, &fallback, 0.0),
            [145.0, 170.0, 195.0]
        );
        assert_eq!(
            facing_trials(Some(&feet(170.0, 50.0)), 25.0, &fallback, 0.0),
            [120.0, 145.0, 170.0, 195.0, 220.0]
        );
        // Feet 160° apart: no evidence of the exact facing, the fan is
        // around the booth's front, and their sum pointing backwards adds
        // the half turn.
        assert_eq!(
            facing_trials(Some(&feet(170.0, 160.0)), 25.0, &fallback, 0.0),
            [-50.0, -25.0, 0.0, 25.0, 50.0, 155.0, 180.0, 205.0]
        );
        assert_eq!(
            facing_trials(Some(&feet(-80.0, 160.0)), 25.0, &fallback, 0.0),
            [-50.0, -25.0, 0.0, 25.0, 50.0]
        );
        assert_eq!(wrap_deg(270.0), -90.0);
        assert_eq!(wrap_deg(-190.0), 170.0);
        assert_eq!(facing_trials(None, 25.0, &fallback, 0.0), fallback);
        // A booth whose front is +X (90°): the fan and the fallback turn
        // with it; feet pointing −X (−90°) are the customer's back to it.
        assert_eq!(
            facing_trials(Some(&feet(100.0, 160.0)), 25.0, &fallback, 90.0),
            [40.0, 65.0, 90.0, 115.0, 140.0]
        );
        assert_eq!(
            facing_trials(Some(&feet(-90.0, 160.0)), 25.0, &fallback, 90.0),
            [40.0, 65.0, 90.0, 115.0, 140.0, 245.0, 270.0, 295.0]
        );
        assert_eq!(
            facing_trials(None, 25.0, &fallback, 90.0),
            [90.0, 180.0, 270.0, 360.0]
        );
    }
}
