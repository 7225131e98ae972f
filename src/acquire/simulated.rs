//! The simulated rig: a scene (body + floor mesh, world frame, m) seen by
//! every camera of a rig through [`crate::synth`], paced in real time, with
//! seeded timestamp jitter and injected faults.
//!
//! **Rendering.** Each camera's view is rendered once: by
//! [`FrameSource::into_streams`] for all cameras in parallel before the
//! capture starts (a stream taken from [`SimulatedRig::streams`] renders on
//! its first `poll` instead), with `synth::raster::render_depth`; the scene
//! is static, and rendering 640×480 costs 5-12 ms per view, which six
//! cameras at 30 fps on two cores could not afford per frame. (A first
//! `poll` that renders may take longer than its `wait`: the one exception
//! to the `CameraStream` rule.)
//!
//! **Noise.** With [`SimOptions::sensor`] every frame is a fresh draw of the
//! camera's sensor model (`synth::sensor::SensorView::frame_image`, keyed by
//! the options' seed, the camera id and the slot `k`; the same model as
//! `synth::sensor::apply_sensor`, drawn with the per-frame sampler of
//! `synth::frames`), so two frames of a still scene differ as two
//! frames of a real camera do; without it every frame is the exact depth in
//! the camera's units. A slot's image is made before the stream waits for its
//! due time (so the frame leaves on time), and while time remains the next
//! slots' images too (up to [`PREFETCH_FRAMES`]); they are kept when the wait
//! runs out.
//!
//! **Pacing.** All streams of a source share one start instant (the first
//! `poll` of any of them, after its image exists). Frame slot `k` of every camera is due at
//! `start + k / fps` (absolute instants on the [`Clock`], so the work of a
//! frame never accumulates into drift); a `poll` whose `wait` runs out
//! before the next due slot returns [`Poll::Pending`].
//!
//! **Frames.** `sequence = k` (the slot), `timestamp_ns = 10⁹ + round(k ·
//! 10⁹ / fps) + j_k`: one second of offset so that jitter never goes below
//! zero, plus the jitter `j_k ~ N(0, jitter_ns²)` clamped to ±⅓ of the frame
//! period, so timestamps are strictly increasing per camera whatever the
//! σ. `j_k` is drawn from a ChaCha8 stream keyed by the seed and the camera
//! id, on stream `k`: the same seed gives the same timestamps, frame by
//! frame, whatever faults are injected. No colour.
//!
//! **Faults** ([`Fault`]; `at_frame` and the frame lists are slots `k`):
//! - `Stall`: the camera is frozen for `duration` from slot `at_frame`'s
//!   due time: no slot due inside `[due(at_frame), due(at_frame) + duration)`
//!   is captured; capture resumes with the first slot due at or after the
//!   end. Observable as no frame for the duration and a sequence gap.
//! - `Disconnect`: the `poll` that reaches slot `at_frame`'s due time
//!   returns `Err(AcquireError::Disconnected)`; the stream then ends.
//! - `Drop`: the listed slots are captured but never delivered: a sequence
//!   gap, the timing of the other frames unchanged.
//! - `Corrupt`: slot `at_frame` is delivered damaged, by [`Corruption`]
//!   kind: `WrongSize` is a [`Frame`] whose depth image is half the
//!   camera's width and height (all zero); `Garbage` is a frame of the right
//!   size filled with seeded random `u16` values; `Unreadable` is the driver
//!   handing over a buffer that cannot be decoded:
//!   `Err(AcquireError::BadFrame)` naming the camera and frame, after which
//!   the stream ends (an `Err` means the camera is gone). The first two
//!   exercise the validation downstream (the session writer refuses a frame
//!   of the wrong size).
//!
//! With [`SimOptions::frames`] = `Some(n)` the stream ends ([`Poll::End`])
//! after slot `n − 1`, whether the last slots were delivered or not.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::clock::{Clock, SystemClock, wait_for};
use super::{AcquireError, CameraStream, Frame, FrameSource, Poll};
use crate::calib::{Camera, Rig};
use crate::geom::TriMesh;
use crate::io::depth_png::DepthImage;
use crate::synth::raster::{SynthError, check_intrinsics, render_depth};
use crate::synth::sensor::{SensorView, check_sensor};
use rayon::prelude::*;

/// Frames a simulated camera makes ahead of their due time (its noise is
/// drawn while it waits: 4 frames = 133 ms at 30 fps, 1.2 MB at 320×240).
pub const PREFETCH_FRAMES: usize = 4;

/// Offset of every simulated timestamp (ns): slot 0 is at 1 s.
pub const TIMESTAMP_OFFSET_NS: u64 = 1_000_000_000;

/// Highest accepted frame rate (frames per second).
pub const MAX_FPS: f64 = 10_000.0;

/// Parameters of a [`SimulatedRig`].
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Frames per second of every camera (`0 < fps ≤` [`MAX_FPS`]).
    pub fps: f64,
    /// Frame slots per camera; `None`: until the pipeline stops polling.
    pub frames: Option<u64>,
    /// σ of the timestamp jitter (ns, `≥ 0`; clamped to ±⅓ period).
    pub jitter_ns: f64,
    /// Seed of the sensor noise, the jitter and garbage frames.
    pub seed: u64,
    /// Apply each camera's sensor model, a fresh draw per frame (else
    /// exact depth).
    pub sensor: bool,
    /// Injected faults (module docs).
    pub faults: Vec<Fault>,
}

impl Default for SimOptions {
    /// 30 fps, until stopped, no jitter, seed 0, sensor on, no faults.
    fn default() -> Self {
        SimOptions {
            fps: 30.0,
            frames: None,
            jitter_ns: 0.0,
            seed: 0,
            sensor: true,
            faults: Vec::new(),
        }
    }
}

/// A fault injected into one camera's stream (module docs for the exact
/// behaviour of each).
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// No frame for `duration` from slot `at_frame` on.
    Stall {
        /// Camera id.
        camera: u16,
        /// First frozen slot.
        at_frame: u64,
        /// How long the camera is frozen.
        duration: Duration,
    },
    /// The camera disconnects at slot `at_frame` (an `Err` from `poll`).
    Disconnect {
        /// Camera id.
        camera: u16,
        /// The slot at whose due time the error comes.
        at_frame: u64,
    },
    /// Frames captured but not delivered.
    Drop {
        /// Camera id.
        camera: u16,
        /// Which slots.
        frames: DropFrames,
    },
    /// A damaged frame at slot `at_frame`.
    Corrupt {
        /// Camera id.
        camera: u16,
        /// The slot.
        at_frame: u64,
        /// How it is damaged.
        kind: Corruption,
    },
}

impl Fault {
    /// The camera the fault is injected into.
    pub fn camera(&self) -> u16 {
        match self {
            Fault::Stall { camera, .. }
            | Fault::Disconnect { camera, .. }
            | Fault::Drop { camera, .. }
            | Fault::Corrupt { camera, .. } => *camera,
        }
    }
}

/// Which slots a [`Fault::Drop`] drops.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DropFrames {
    /// Every n-th slot: `k % n == n − 1` (n ≥ 1; 1 drops every frame).
    EveryNth(u64),
    /// These slots.
    At(Vec<u64>),
}

/// How a [`Fault::Corrupt`] frame is damaged (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corruption {
    /// Delivered with a depth image of half the width and height.
    WrongSize,
    /// Delivered with the right size but random depth values.
    Garbage,
    /// Not deliverable: `Err(BadFrame)`, and the stream ends.
    Unreadable,
}

/// A rig of simulated cameras looking at a static scene (module docs).
#[derive(Debug, Clone)]
pub struct SimulatedRig {
    rig: Rig,
    scene: Arc<TriMesh>,
    options: SimOptions,
    clock: Arc<dyn Clock>,
}

impl SimulatedRig {
    /// A simulated `rig` (its true calibration: the one images are rendered
    /// with) seeing `scene` (world frame, m; include the floor, e.g. with
    /// `synth::scan::with_floor`). Checks the options, the faults' cameras,
    /// the mesh and every camera's pose and sensor parameters, so that
    /// rendering cannot fail later.
    pub fn new(
        rig: &Rig,
        scene: &TriMesh,
        options: SimOptions,
    ) -> Result<SimulatedRig, AcquireError> {
        if !(options.fps.is_finite() && options.fps > 0.0 && options.fps <= MAX_FPS) {
            return Err(AcquireError::BadParameter {
                field: "fps",
                value: options.fps.to_string(),
                expected: "a frame rate > 0 and <= 10000 frames per second",
            });
        }
        if !(options.jitter_ns.is_finite() && options.jitter_ns >= 0.0) {
            return Err(AcquireError::BadParameter {
                field: "jitter_ns",
                value: options.jitter_ns.to_string(),
                expected: "a finite standard deviation >= 0 (ns)",
            });
        }
        for fault in &options.faults {
            if rig.camera(fault.camera()).is_none() {
                return Err(AcquireError::BadParameter {
                    field: "faults.camera",
                    value: fault.camera().to_string(),
                    expected: "a camera id of the rig",
                });
            }
            if let Fault::Drop {
                frames: DropFrames::EveryNth(0),
                ..
            } = fault
            {
                return Err(AcquireError::BadParameter {
                    field: "faults.every_nth",
                    value: "0".to_string(),
                    expected: "n >= 1 (drop every n-th frame)",
                });
            }
        }
        scene.validate().map_err(|e| AcquireError::BadParameter {
            field: "scene",
            value: e.to_string(),
            expected: "a mesh with valid indices and finite vertices",
        })?;
        for camera in &rig.cameras {
            let render = |source| AcquireError::Render {
                camera: camera.id,
                source,
            };
            check_sensor(camera).map_err(render)?;
            check_intrinsics(camera).map_err(render)?;
            camera.camera_to_world().map_err(|source| {
                render(SynthError::NotRigid {
                    camera: camera.id,
                    source,
                })
            })?;
        }
        Ok(SimulatedRig {
            rig: rig.clone(),
            scene: Arc::new(scene.clone()),
            options,
            clock: Arc::new(SystemClock),
        })
    }

    /// The same rig paced on `clock` (tests use a
    /// [`super::clock::ManualClock`]).
    pub fn with_clock(mut self, clock: Arc<dyn Clock>) -> SimulatedRig {
        self.clock = clock;
        self
    }

    /// The options.
    pub fn options(&self) -> &SimOptions {
        &self.options
    }

    /// The streams, one per rig camera, ascending by id, sharing one start
    /// instant (what [`FrameSource::into_streams`] returns, typed).
    pub fn streams(&self) -> Vec<SimStream> {
        let start = Arc::new(OnceLock::new());
        let mut cameras: Vec<&Camera> = self.rig.cameras.iter().collect();
        cameras.sort_by_key(|c| c.id);
        cameras
            .into_iter()
            .map(|camera| SimStream::new(self, camera.clone(), Arc::clone(&start)))
            .collect()
    }
}

impl FrameSource for SimulatedRig {
    fn describe(&self) -> String {
        format!(
            "simulated {} ({} cameras, {} fps, seed {})",
            self.rig.name,
            self.rig.cameras.len(),
            self.options.fps,
            self.options.seed
        )
    }

    /// Renders every camera's view first (in parallel), so the capture's
    /// clock starts with every image ready: a render on the first poll
    /// would make the first slots due before their image exists, and the
    /// cameras would then deliver a burst of late frames.
    fn into_streams(self: Box<Self>) -> Result<Vec<Box<dyn CameraStream>>, AcquireError> {
        let mut streams = self.streams();
        streams.par_iter_mut().try_for_each(|s| {
            s.view = Some(s.render()?);
            Ok::<(), AcquireError>(())
        })?;
        Ok(streams
            .into_iter()
            .map(|s| Box::new(s) as Box<dyn CameraStream>)
            .collect())
    }
}

/// The faults of one camera, by slot.
#[derive(Debug, Default)]
struct CameraFaults {
    disconnect: Option<u64>,
    stalls: Vec<(u64, Duration)>,
    drop_every: Vec<u64>,
    drop_at: BTreeSet<u64>,
    corrupt: BTreeMap<u64, Corruption>,
}

/// A camera's rendered view, ready to make frames from.
#[derive(Debug)]
enum View {
    /// The exact depth image, every frame the same.
    Exact(DepthImage),
    /// The view prepared for the sensor model: a fresh draw per frame.
    Sensor(Box<SensorView>),
}

impl View {
    /// The image of slot `k`.
    fn frame(&self, seed: u64, k: u64) -> DepthImage {
        match self {
            View::Exact(image) => image.clone(),
            View::Sensor(view) => view.frame_image(seed, k),
        }
    }

    fn size(&self) -> (u32, u32) {
        match self {
            View::Exact(image) => (image.width, image.height),
            View::Sensor(view) => (view.camera().width, view.camera().height),
        }
    }
}

/// One simulated camera's stream (module docs).
#[derive(Debug)]
pub struct SimStream {
    camera: Camera,
    scene: Arc<TriMesh>,
    sensor: bool,
    seed: u64,
    fps: f64,
    jitter_ns: f64,
    frames: Option<u64>,
    faults: CameraFaults,
    view: Option<View>,
    /// Images made ahead for slots whose due time has not come yet, by
    /// ascending slot (at most [`PREFETCH_FRAMES`]).
    ready: VecDeque<(u64, DepthImage)>,
    slot: u64,
    done: bool,
    clock: Arc<dyn Clock>,
    start: Arc<OnceLock<Instant>>,
}

impl SimStream {
    fn new(rig: &SimulatedRig, camera: Camera, start: Arc<OnceLock<Instant>>) -> SimStream {
        let mut faults = CameraFaults::default();
        for fault in rig
            .options
            .faults
            .iter()
            .filter(|f| f.camera() == camera.id)
        {
            match fault {
                Fault::Stall {
                    at_frame, duration, ..
                } => faults.stalls.push((*at_frame, *duration)),
                Fault::Disconnect { at_frame, .. } => {
                    faults.disconnect =
                        Some(faults.disconnect.map_or(*at_frame, |d| d.min(*at_frame)));
                }
                Fault::Drop {
                    frames: DropFrames::EveryNth(n),
                    ..
                } => faults.drop_every.push(*n),
                Fault::Drop {
                    frames: DropFrames::At(list),
                    ..
                } => faults.drop_at.extend(list.iter().copied()),
                Fault::Corrupt { at_frame, kind, .. } => {
                    faults.corrupt.insert(*at_frame, *kind);
                }
            }
        }
        SimStream {
            camera,
            scene: Arc::clone(&rig.scene),
            sensor: rig.options.sensor,
            seed: rig.options.seed,
            fps: rig.options.fps,
            jitter_ns: rig.options.jitter_ns,
            frames: rig.options.frames,
            faults,
            view: None,
            ready: VecDeque::new(),
            slot: 0,
            done: false,
            clock: Arc::clone(&rig.clock),
            start,
        }
    }

    /// Due time of slot `k` after the start (ns).
    fn offset_ns(&self, k: u64) -> u64 {
        (k as f64 * 1e9 / self.fps).round() as u64
    }

    fn skipped(&self, k: u64) -> bool {
        let t = self.offset_ns(k);
        self.faults.drop_at.contains(&k)
            || self
                .faults
                .drop_every
                .iter()
                .any(|&n| n > 0 && k % n == n - 1)
            || self.faults.stalls.iter().any(|&(a, d)| {
                let from = self.offset_ns(a);
                k >= a && t < from.saturating_add(u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
            })
    }

    /// A generator keyed by the seed and the camera on stream `k`; `tag`
    /// separates the uses (jitter, garbage).
    fn rng(&self, tag: u8, k: u64) -> ChaCha8Rng {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&self.seed.to_le_bytes());
        key[8..10].copy_from_slice(&self.camera.id.to_le_bytes());
        key[10] = 0xAC;
        key[11] = tag;
        let mut rng = ChaCha8Rng::from_seed(key);
        rng.set_stream(k);
        rng
    }

    fn timestamp_ns(&self, k: u64) -> u64 {
        let mut t = TIMESTAMP_OFFSET_NS.saturating_add(self.offset_ns(k));
        if self.jitter_ns > 0.0 {
            let n: f64 = StandardNormal.sample(&mut self.rng(1, k));
            let limit = 1e9 / self.fps / 3.0;
            let j = (n * self.jitter_ns).clamp(-limit, limit).round();
            t = if j < 0.0 {
                t.saturating_sub(j.abs() as u64)
            } else {
                t.saturating_add(j as u64)
            };
        }
        t
    }

    /// Whether slot `k` delivers an image of the view (not a fault, within
    /// the frame limit).
    fn delivers_view(&self, k: u64) -> bool {
        self.frames.is_none_or(|n| k < n)
            && self.faults.disconnect.is_none_or(|d| k < d)
            && !self.faults.corrupt.contains_key(&k)
            && !self.skipped(k)
    }

    /// Makes slot `k`'s image if it is not made yet, then the images of the
    /// slots after it (up to [`PREFETCH_FRAMES`] in all) while the clock is
    /// before `until`.
    fn make_ahead(&mut self, k: u64, until: Instant) {
        let Some(view) = &self.view else { return };
        while self.ready.front().is_some_and(|(slot, _)| *slot < k) {
            self.ready.pop_front();
        }
        if self.delivers_view(k) && self.ready.front().is_none_or(|(slot, _)| *slot != k) {
            self.ready.push_front((k, view.frame(self.seed, k)));
        }
        let mut next = self.ready.back().map_or(k, |(slot, _)| *slot) + 1;
        while self.ready.len() < PREFETCH_FRAMES
            && self.clock.now() < until
            && next < k + 2 * PREFETCH_FRAMES as u64
        {
            if self.delivers_view(next) {
                self.ready.push_back((next, view.frame(self.seed, next)));
            }
            next += 1;
        }
    }

    fn render(&self) -> Result<View, AcquireError> {
        let err = |source| AcquireError::Render {
            camera: self.camera.id,
            source,
        };
        let view = render_depth(&self.scene, &self.camera).map_err(err)?;
        if self.sensor {
            let prepared = SensorView::new(&view, &self.scene, &self.camera).map_err(err)?;
            Ok(View::Sensor(Box::new(prepared)))
        } else {
            Ok(View::Exact(view.to_depth_image(&self.camera)))
        }
    }
}

impl CameraStream for SimStream {
    fn camera(&self) -> u16 {
        self.camera.id
    }

    fn poll(&mut self, wait: Duration) -> Result<Poll, AcquireError> {
        if self.done {
            return Ok(Poll::End);
        }
        if self.view.is_none() {
            match self.render() {
                Ok(view) => self.view = Some(view),
                Err(e) => {
                    self.done = true;
                    return Err(e);
                }
            }
        }
        let start = *self.start.get_or_init(|| self.clock.now());
        loop {
            if self.frames.is_some_and(|n| self.slot >= n) {
                self.done = true;
                return Ok(Poll::End);
            }
            if self.faults.disconnect != Some(self.slot) && self.skipped(self.slot) {
                self.slot += 1;
                continue;
            }
            break;
        }
        let k = self.slot;
        let corruption = self.faults.corrupt.get(&k).copied();
        let due = start
            .checked_add(Duration::from_nanos(self.offset_ns(k)))
            .unwrap_or(start);
        // The slot's image, and the next slots' while there is time, before
        // the wait: the frame leaves on time even when the machine is busy.
        let polled = self.clock.now();
        let until = due.min(polled.checked_add(wait).unwrap_or(due));
        self.make_ahead(k, until);
        if !wait_for(self.clock.as_ref(), due, wait) {
            return Ok(Poll::Pending);
        }
        if self.faults.disconnect == Some(k) {
            self.done = true;
            return Err(AcquireError::Disconnected {
                camera: self.camera.id,
                reason: format!("simulated disconnect at frame {k}"),
            });
        }
        if corruption == Some(Corruption::Unreadable) {
            self.done = true;
            return Err(AcquireError::BadFrame {
                what: format!("simulated camera {} frame {k}", self.camera.id),
                reason: "the driver returned an undecodable buffer (injected fault)".to_string(),
            });
        }
        // Rendered above; `None` cannot happen here.
        let Some(view) = &self.view else {
            return Ok(Poll::End);
        };
        let (width, height) = view.size();
        let depth = match corruption {
            // Made ahead by `make_ahead` (a later slot's image stays queued).
            None | Some(Corruption::Unreadable) => {
                if self.ready.front().is_some_and(|(slot, _)| *slot == k) {
                    self.ready
                        .pop_front()
                        .map_or_else(|| view.frame(self.seed, k), |(_, i)| i)
                } else {
                    view.frame(self.seed, k)
                }
            }
            Some(Corruption::WrongSize) => DepthImage::new((width / 2).max(1), (height / 2).max(1)),
            Some(Corruption::Garbage) => {
                let mut rng = self.rng(2, k);
                let mut garbage = DepthImage::new(width, height);
                for d in &mut garbage.data {
                    *d = rng.next_u32() as u16;
                }
                garbage
            }
        };
        self.slot += 1;
        Ok(Poll::Frame(Frame {
            camera: self.camera.id,
            sequence: k,
            timestamp_ns: self.timestamp_ns(k),
            depth,
            color: None,
        }))
    }
}
