//! The simulated ball rig: every camera of a rig looking at the calibration
//! ball wherever the (simulated) operator holds it right now, for
//! `scanbooth capture --target ball` without cameras.
//!
//! The ball lives behind a [`BallHandle`] shared by the streams and the
//! operator ([`super::operator::SimulatedOperator`]): setting it bumps
//! a version. Each stream paces frame slot `k` at `start + k/fps` on its
//! [`Clock`] (`start`: its first poll); when a slot is due it renders its
//! view if the version changed since its last render
//! ([`crate::synth::target::render_ball_view`]: exact ray casting, the
//! camera's sensor model seeded by the source seed, the version and the
//! camera id, the corruption), else repeats the image. `timestamp_ns =
//! 10⁹ + round(k·10⁹/fps)`, `sequence = k`. A render takes longer than a
//! frame period at 640×480 (10-30 ms): the slot is delivered late, and the
//! following slots come as the clock allows. No faults, no colour.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use super::clock::{Clock, SystemClock};
use super::{AcquireError, CameraStream, Frame, FrameSource, Poll};
use crate::calib::{Camera, Rig};
use crate::io::depth_png::DepthImage;
use crate::synth::sensor::check_sensor;
use crate::synth::target::{Corruption, HeldBall, render_ball_view};

/// Where the ball is: shared by the streams and whoever moves it.
#[derive(Debug, Clone, Default)]
pub struct BallHandle {
    inner: Arc<Mutex<(u64, Option<HeldBall>)>>,
}

impl BallHandle {
    /// Puts the ball at `ball` (`None`: out of the booth); the streams'
    /// next frames show it.
    pub fn set(&self, ball: Option<HeldBall>) {
        let mut g = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        g.0 += 1;
        g.1 = ball;
    }

    /// The version (bumped by every [`BallHandle::set`]) and the ball.
    pub fn get(&self) -> (u64, Option<HeldBall>) {
        *self.inner.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Settings of the simulated ball rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallRigOptions {
    /// Frames per second (default 30).
    pub fps: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Apply the cameras' sensor models (default true).
    pub sensor: bool,
    /// Pixel corruption after the sensor model (default none).
    pub corruption: Corruption,
}

impl Default for BallRigOptions {
    fn default() -> Self {
        BallRigOptions {
            fps: 30.0,
            seed: 0,
            sensor: true,
            corruption: Corruption::default(),
        }
    }
}

/// The simulated ball rig (module docs).
#[derive(Debug, Clone)]
pub struct SimulatedBallRig {
    rig: Rig,
    handle: BallHandle,
    options: BallRigOptions,
    clock: Arc<dyn Clock>,
}

impl SimulatedBallRig {
    /// `rig` (its true calibration: the views are rendered with it) seeing
    /// the ball of `handle`. Checks the frame rate and every camera's pose
    /// and sensor model.
    pub fn new(
        rig: &Rig,
        handle: BallHandle,
        options: BallRigOptions,
    ) -> Result<SimulatedBallRig, AcquireError> {
        if !(options.fps.is_finite()
            && options.fps > 0.0
            && options.fps <= super::simulated::MAX_FPS)
        {
            return Err(AcquireError::BadParameter {
                field: "fps",
                value: options.fps.to_string(),
                expected: "a frame rate in (0, 10000] frames per second",
            });
        }
        for camera in &rig.cameras {
            check_sensor(camera).map_err(|source| AcquireError::Render {
                camera: camera.id,
                source,
            })?;
            camera.camera_to_world().map_err(|e| AcquireError::Render {
                camera: camera.id,
                source: crate::synth::raster::SynthError::NotRigid {
                    camera: camera.id,
                    source: e,
                },
            })?;
        }
        Ok(SimulatedBallRig {
            rig: rig.clone(),
            handle,
            options,
            clock: Arc::new(SystemClock),
        })
    }

    /// The same rig paced on `clock`.
    pub fn with_clock(mut self, clock: Arc<dyn Clock>) -> SimulatedBallRig {
        self.clock = clock;
        self
    }
}

impl FrameSource for SimulatedBallRig {
    fn describe(&self) -> String {
        format!(
            "simulated {} with the calibration ball ({} cameras, seed {})",
            self.rig.name,
            self.rig.cameras.len(),
            self.options.seed
        )
    }

    fn into_streams(self: Box<Self>) -> Result<Vec<Box<dyn CameraStream>>, AcquireError> {
        let mut cameras: Vec<Camera> = self.rig.cameras.clone();
        cameras.sort_by_key(|c| c.id);
        Ok(cameras
            .into_iter()
            .map(|camera| {
                Box::new(BallStream {
                    camera,
                    handle: self.handle.clone(),
                    options: self.options,
                    clock: Arc::clone(&self.clock),
                    start: None,
                    slot: 0,
                    cache: None,
                }) as Box<dyn CameraStream>
            })
            .collect())
    }
}

/// One camera of the simulated ball rig.
#[derive(Debug)]
struct BallStream {
    camera: Camera,
    handle: BallHandle,
    options: BallRigOptions,
    clock: Arc<dyn Clock>,
    start: Option<Instant>,
    slot: u64,
    cache: Option<(u64, DepthImage)>,
}

impl CameraStream for BallStream {
    fn camera(&self) -> u16 {
        self.camera.id
    }

    fn poll(&mut self, wait: Duration) -> Result<Poll, AcquireError> {
        let now = self.clock.now();
        let start = *self.start.get_or_insert(now);
        let offset = Duration::from_secs_f64(self.slot as f64 / self.options.fps);
        let due = start + offset;
        if due > now + wait {
            self.clock.sleep_until(now + wait);
            return Ok(Poll::Pending);
        }
        self.clock.sleep_until(due);
        let (version, ball) = self.handle.get();
        if self.cache.as_ref().is_none_or(|(v, _)| *v != version) {
            let seed = self.options.seed ^ version.wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let image = render_ball_view(
                ball.as_ref(),
                &self.camera,
                seed,
                self.options.sensor,
                &self.options.corruption,
            )
            .map_err(|source| AcquireError::Render {
                camera: self.camera.id,
                source,
            })?;
            self.cache = Some((version, image));
        }
        let depth = self
            .cache
            .as_ref()
            .map(|(_, image)| image.clone())
            .ok_or_else(|| AcquireError::Disconnected {
                camera: self.camera.id,
                reason: "no image rendered".into(),
            })?;
        let k = self.slot;
        self.slot += 1;
        Ok(Poll::Frame(Frame {
            camera: self.camera.id,
            sequence: k,
            timestamp_ns: 1_000_000_000 + (offset.as_nanos() as u64),
            depth,
            color: None,
        }))
    }
}
