//! The simulated operator of `scanbooth capture --target ball`: answers the
//! capture's requests by moving the ball of a [`BallHandle`] (the simulated
//! ball rig of [`super::ball`] shows it) to where it was asked, missing by
//! a seeded error ([`held_at`]).

use super::ball::BallHandle;
use crate::calib::target::TargetError;
use crate::calib::target::capture::{HoldRequest, Operator, Progress, ShotOutcome};
use crate::synth::target::{HeldBall, held_at};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The simulated operator of `capture --target ball`: holds the ball where
/// asked ([`held_at`], seeded by the position and the attempt), and on a
/// first ask, with probability `miss_probability`, has not brought it into
/// the booth yet (the ball is out of every view), so that the capture's
/// re-ask is exercised.
#[derive(Debug, Clone)]
pub struct SimulatedOperator {
    handle: BallHandle,
    radius: f64,
    hold_sigma_m: f64,
    miss_probability: f64,
    seed: u64,
    held: Vec<Option<HeldBall>>,
}

impl SimulatedOperator {
    /// An operator moving the ball of `handle` (radius m), missing the
    /// asked position by `hold_sigma_m` per axis (σ, m).
    pub fn new(
        handle: BallHandle,
        radius: f64,
        hold_sigma_m: f64,
        miss_probability: f64,
        seed: u64,
    ) -> SimulatedOperator {
        SimulatedOperator {
            handle,
            radius,
            hold_sigma_m,
            miss_probability,
            seed,
            held: Vec::new(),
        }
    }

    /// Where the ball was at every ask so far (`None`: not in the booth).
    pub fn held(&self) -> &[Option<HeldBall>] {
        &self.held
    }
}

impl Operator for SimulatedOperator {
    fn hold(&mut self, request: &HoldRequest<'_>) -> Result<(), TargetError> {
        let seed = self
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(((request.position.index as u64) << 8) + request.attempt as u64);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let ball = if request.attempt == 0 && rng.random::<f64>() < self.miss_probability {
            None
        } else {
            Some(held_at(
                request.position.centre,
                self.radius,
                self.hold_sigma_m,
                seed,
            ))
        };
        self.held.push(ball);
        self.handle.set(ball);
        Ok(())
    }

    fn shot_done(&mut self, _outcome: &ShotOutcome, _progress: &Progress) {}
}
