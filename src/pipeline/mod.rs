//! The threaded capture pipeline (DESIGN.md §1; docs/pipeline.md has the
//! diagram and the channel capacities).
//!
//! ```text
//! camera threads ─frames─► assembly ─shots─► persist ─persisted─► process ─views─► merge ─merged─► sink
//! (one per stream)         (Assemble)        (SessionWriter)      (rayon)          (MergeStage)   (ShotSink)
//! ```
//!
//! Every stage is a thread inside one `std::thread::scope`, joined by
//! bounded crossbeam channels. Dropping a sender is the shutdown: a stage
//! ends when its input disconnects, so stopping the camera threads drains
//! everything already captured through the later stages.
//!
//! - **Persist first**: a shot goes on to processing only after
//!   [`crate::io::session::SessionWriter::add_shot`] acknowledged it (frames
//!   and manifest fsynced). With `process: false` nothing after persist runs.
//! - **Backpressure** ([`Backpressure`]): by default a camera thread waits
//!   at most [`Backpressure::DropAfter`] for room in the frame channel, then
//!   drops the frame. Drops are counted per camera in the report, recorded as
//!   `dropped_frames` camera events in the session, and the report says
//!   persistence could not keep up. The capture **continues** (a booth
//!   customer is only there for a few seconds; the shots missing a camera are
//!   flagged incomplete). [`Backpressure::Block`] makes sources wait instead
//!   (replay: nothing may be lost).
//! - **Camera errors**: a stream's `Err` records a `disconnected` event, the
//!   assembler is told `camera_gone`, the others go on. When every stream has
//!   ended the capture ends (all of them disconnected: `failed`).
//! - **Stop**: [`StopHandle`] (Ctrl-C) → `interrupted`; `duration` (capture
//!   time by frame timestamps, with a wall-clock backstop) or `max_shots` →
//!   `complete`; an error or panic in any stage → `failed`
//!   with the reason. The session is always finished with that status.
//!
//! Runtime failures do not make [`run_capture`] return `Err`: the capture
//! ran, the session holds what was acknowledged, and the
//! [`PipelineReport::status`] says how it ended. `Err` is for what prevents
//! a start (bad options, a source that cannot open, a session folder that
//! cannot be created).

mod assemble;
mod merge;
mod report;
mod run;
mod stages;
mod stop;

use std::time::Duration;

pub use crate::acquire::{AssembledShot, AssemblyOptions};
pub use assemble::Assemble;
pub use merge::{CollectSink, ConcatMerge, MergeStage, MergedShot, NullSink, ShotSink, StageError};
pub use report::{CameraEnd, CameraReport, PipelineReport, QueueReport, StageReport};
pub use run::{run_capture, run_capture_into, shot_assembler};
pub use stop::StopHandle;

use crate::acquire::AcquireError;
use crate::depth::ProcessOptions;
use crate::error::{Classify, ErrorClass};
use crate::io::session::SessionError;

/// What a camera thread does when the frame channel stays full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backpressure {
    /// Wait at most this long for room, then drop the frame (counted,
    /// recorded as a `dropped_frames` event). Also applies between persist
    /// and processing: a persisted shot that processing cannot take within
    /// this time is not processed (counted; its frames are safe on disk).
    DropAfter(Duration),
    /// Wait as long as it takes (the source is slowed down; nothing is
    /// dropped). Still stops promptly if a stage fails.
    Block,
}

/// Capacities of the channels (items). Defaults and why:
/// - `frames_per_camera` = 2: the frame channel holds two frames per camera
///   (two shots, 66 ms at 30 fps): enough for scheduling jitter; buffering
///   for the disk is the shots channel's job, and more here would only hide
///   that persistence falls behind;
/// - `shots` = 8: about 270 ms of shots at 30 fps (8 × 6 × 0.6 MB ≈ 30 MB at
///   640×480), enough to ride out an fsync burst of the disk;
/// - `persisted` = 2: processing a shot takes tens of ms; one shot waiting
///   keeps it busy, more only adds latency and memory;
/// - `views` = 1 and `merged` = 1: merge (ICP) is the slowest stage and the
///   sink writes one file per shot; one item waiting keeps each busy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Capacities {
    /// Frame-channel capacity per camera stream (cameras → assembly).
    pub frames_per_camera: usize,
    /// Assembled shots waiting to be persisted (assembly → persist).
    pub shots: usize,
    /// Persisted shots waiting for processing (persist → process).
    pub persisted: usize,
    /// Processed shots waiting to be merged (process → merge).
    pub views: usize,
    /// Merged shots waiting for the sink (merge → sink).
    pub merged: usize,
}

impl Default for Capacities {
    fn default() -> Self {
        Capacities {
            frames_per_camera: 2,
            shots: 8,
            persisted: 2,
            views: 1,
            merged: 1,
        }
    }
}

/// Settings of a capture run.
#[derive(Debug, Clone)]
pub struct PipelineOptions {
    /// Process and merge each persisted shot (false: capture only).
    pub process: bool,
    /// Settings of [`crate::depth::process_view`].
    pub process_options: ProcessOptions,
    /// Settings of the default shot assembler.
    pub assembly: AssemblyOptions,
    /// Stop (status `complete`) once this many shots are persisted; frames
    /// captured after that are counted as `after_limit`.
    pub max_shots: Option<usize>,
    /// Stop (status `complete`) after this much capture time: the shots
    /// whose reference timestamps lie within `duration` of the first
    /// shot's are persisted, the first one after that ends the run (its
    /// frames and later ones count as `after_limit`, like `max_shots`). A
    /// wall-clock backstop ends the run at
    /// [`wall_backstop`]`(duration)` after the start if the cameras have not
    /// ended by then (a stalled source, a clock that does not advance), so a
    /// loaded machine that delivers late still records every frame slot.
    pub duration: Option<Duration>,
    /// Stop on request (status `interrupted`).
    pub stop: StopHandle,
    /// The `wait` given to [`crate::acquire::CameraStream::poll`], and the
    /// tick of shot assembly's timeout checks: bounds how late a stop is
    /// seen (default 20 ms).
    pub poll_wait: Duration,
    /// What camera threads do when the frame channel stays full (default
    /// drop after 100 ms, three frame periods at 30 fps).
    pub backpressure: Backpressure,
    /// Channel capacities.
    pub capacities: Capacities,
    /// Group commit: at most this many shots per manifest write (≥ 1,
    /// default 8). The persist stage never waits to fill a batch: it takes
    /// the shot it received plus whatever is already queued, so a batch is
    /// larger than 1 only when persistence is behind. See docs/pipeline.md,
    /// "Persistence rate".
    pub group_commit: usize,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        PipelineOptions {
            process: true,
            process_options: ProcessOptions::default(),
            assembly: AssemblyOptions::default(),
            max_shots: None,
            duration: None,
            stop: StopHandle::new(),
            poll_wait: Duration::from_millis(20),
            backpressure: Backpressure::DropAfter(Duration::from_millis(100)),
            capacities: Capacities::default(),
            group_commit: 8,
        }
    }
}

/// Errors that prevent a capture from starting (runtime failures end up in
/// [`PipelineReport::status`] instead).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The frame source could not open its streams.
    #[error("opening the frame source: {0}")]
    Source(#[from] AcquireError),
    /// The session folder could not be created or finished.
    #[error("session: {0}")]
    Session(#[from] SessionError),
    /// The source gave no streams.
    #[error("{source_name}: the source has no camera streams")]
    NoStreams {
        /// The source.
        source_name: String,
    },
    /// A stream's camera is not in the rig, or appears twice.
    #[error("{source_name}: camera {camera}: {problem} (rig cameras: {rig_cameras:?})")]
    BadStream {
        /// The source.
        source_name: String,
        /// The stream's camera id.
        camera: u16,
        /// What is wrong.
        problem: &'static str,
        /// The rig's camera ids.
        rig_cameras: Vec<u16>,
    },
    /// An option is out of range.
    #[error("pipeline option {field} = {value}: expected {expected}")]
    BadOption {
        /// The field of [`PipelineOptions`].
        field: &'static str,
        /// Its value.
        value: String,
        /// What is accepted.
        expected: &'static str,
    },
}

impl Classify for PipelineError {
    fn class(&self) -> ErrorClass {
        match self {
            PipelineError::Source(e) => e.class(),
            PipelineError::Session(e) => e.class(),
            PipelineError::NoStreams { .. }
            | PipelineError::BadStream { .. }
            | PipelineError::BadOption { .. } => ErrorClass::BadInput,
        }
    }
}

/// The wall-clock backstop of a capture of `duration` (by frame timestamps,
/// [`PipelineOptions::duration`]): twice the duration plus 2 s.
pub fn wall_backstop(duration: Duration) -> Duration {
    duration
        .saturating_mul(2)
        .saturating_add(Duration::from_secs(2))
}
