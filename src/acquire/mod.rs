//! Frame sources: where depth frames come from (DESIGN.md §1, §4.4).
//!
//! Three kinds of source share one interface:
//! - **replay** (`replay`): a recorded session folder, or a folder of
//!   per-camera PLY clouds, at the recorded pace or as fast as possible;
//! - **simulated rig** (`simulated`): a body rendered through [`crate::synth`]
//!   for each camera, paced in real time, with timestamp jitter and injected
//!   faults (stalls, disconnects, dropped frames);
//! - **live** (`live`, feature `live`): V4L2 depth nodes (`Z16 ` / `Y16 `);
//! - **simulated ball rig** (`ball`): the calibration ball where the
//!   simulated operator (`operator`) holds it, for `capture --target ball`.
//!
//! A [`FrameSource`] hands out one [`CameraStream`] per camera. The pipeline
//! runs each stream in its own thread, calling [`CameraStream::poll`] in a
//! loop; a stream never spawns threads itself and never blocks longer than
//! the `wait` it is given, so stopping is always prompt.
//!
//! Time: every timestamp is in nanoseconds of one monotonic clock per
//! source (the capturing host's for live and simulated sources, the recorded
//! one for replay). Shot assembly groups frames by these timestamps.

pub mod assembly;
pub mod ball;
pub mod clock;
pub mod live;
pub mod operator;
pub mod replay;
pub mod simulated;

use std::time::Duration;

use crate::io::depth_png::{ColorImage, DepthImage};

pub use assembly::{AssembledShot, AssemblyOptions, AssemblyStats, LateFrame, ShotAssembler};
pub use clock::{Clock, ManualClock, SystemClock};
pub use live::{DepthFourCc, decode_depth, decode_y16, decode_z16};
pub use replay::{Pacing, PlyView, PlyViews, ReplaySource, read_ply_views};
pub use simulated::{Corruption, DropFrames, Fault, SimOptions, SimulatedRig};

/// One camera's frame as a source delivers it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Camera id (as in the rig file).
    pub camera: u16,
    /// Per-camera frame counter, starting at 0; a gap means frames were
    /// dropped before they reached us.
    pub sequence: u64,
    /// Capture time (ns, the source's monotonic clock).
    pub timestamp_ns: u64,
    /// The raw depth frame (stored units: `depth_scale` per metre).
    pub depth: DepthImage,
    /// The optional registered 8-bit RGB colour frame.
    pub color: Option<ColorImage>,
}

/// What one [`CameraStream::poll`] call yields.
#[derive(Debug, Clone, PartialEq)]
pub enum Poll {
    /// A new frame.
    Frame(Frame),
    /// No frame within the wait; call again (a stall is decided by shot
    /// assembly's timeout, not by the stream).
    Pending,
    /// The stream has ended normally (a replay ran out of frames, the
    /// simulated capture reached its frame count). Do not poll again.
    End,
}

/// A camera's stream of frames, run in its own thread by the pipeline.
pub trait CameraStream: Send {
    /// The camera id of every frame this stream yields.
    fn camera(&self) -> u16;

    /// Waits at most `wait` for the next frame. An `Err` means the camera is
    /// gone (disconnected, unreadable): the pipeline records a
    /// `Disconnected` camera event and stops polling this stream.
    fn poll(&mut self, wait: Duration) -> Result<Poll, AcquireError>;
}

/// A set of camera streams (one per rig camera it serves).
pub trait FrameSource {
    /// Short human-readable name for reports (`replay SESSION`, `simulated
    /// booth6 seed 7`, `live`).
    fn describe(&self) -> String;

    /// Opens the streams, one per camera, ascending by camera id. Called
    /// once; the source is consumed.
    fn into_streams(self: Box<Self>) -> Result<Vec<Box<dyn CameraStream>>, AcquireError>;
}

/// Errors of frame sources.
#[derive(Debug, thiserror::Error)]
pub enum AcquireError {
    /// A camera disconnected or stopped working while streaming.
    #[error("camera {camera}: disconnected: {reason}")]
    Disconnected {
        /// Camera id.
        camera: u16,
        /// What happened.
        reason: String,
    },
    /// A source could not be opened (missing folder, unknown device).
    #[error("{source_name}: cannot open: {reason}")]
    Open {
        /// The source (a path or device).
        source_name: String,
        /// Why.
        reason: String,
    },
    /// A recorded or delivered frame is malformed (names file and field).
    #[error("{what}: bad frame: {reason}")]
    BadFrame {
        /// The file or device.
        what: String,
        /// What was wrong and what was expected.
        reason: String,
    },
    /// A parameter of the source is out of range.
    #[error("{field} = {value}: expected {expected}")]
    BadParameter {
        /// The parameter.
        field: &'static str,
        /// Its value, as given.
        value: String,
        /// What is accepted.
        expected: &'static str,
    },
    /// The recorded session cannot be opened or read (the session error
    /// names the folder or file and the field).
    #[error(transparent)]
    Session(#[from] crate::io::session::SessionError),
    /// A per-camera PLY cloud cannot be read (names the file).
    #[error(transparent)]
    Ply(#[from] crate::io::ply::PlyError),
    /// The simulated rig cannot render a camera's view.
    #[error("simulated camera {camera}: {source}")]
    Render {
        /// Camera id.
        camera: u16,
        /// The renderer's error (names the field).
        #[source]
        source: crate::synth::raster::SynthError,
    },
}

impl crate::error::Classify for AcquireError {
    fn class(&self) -> crate::error::ErrorClass {
        use crate::error::ErrorClass;
        match self {
            AcquireError::Disconnected { .. } => ErrorClass::Runtime,
            AcquireError::Session(e) => e.class(),
            AcquireError::Ply(e) => e.class(),
            AcquireError::Render { source, .. } => source.class(),
            AcquireError::Open { .. }
            | AcquireError::BadFrame { .. }
            | AcquireError::BadParameter { .. } => ErrorClass::BadInput,
        }
    }
}
