//! [`PipelineReport`]: what a capture did, per camera, stage and channel
//! (JSON via serde, a human summary via `Display`).

use std::fmt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

use serde::Serialize;

use crate::io::session::{CameraEvent, CameraEventKind, SessionStatus};

/// The result of a capture run.
#[derive(Debug, Clone, Serialize)]
pub struct PipelineReport {
    /// The frame source ([`crate::acquire::FrameSource::describe`]).
    pub source: String,
    /// The session folder written.
    pub session_dir: PathBuf,
    /// The final status of the capture (also the session's, if
    /// `status_written`).
    pub status: SessionStatus,
    /// Whether the final status was written to `session.json`. False when
    /// the manifest could not be written any more: the session then stays
    /// `recording` on disk, every listed shot still valid.
    pub status_written: bool,
    /// Wall-clock duration of the run (ms).
    pub wall_time_ms: f64,
    /// Whether shots were processed and merged (false: capture only).
    pub processing_enabled: bool,
    /// Shots acknowledged by the session writer (durable on disk).
    pub shots_persisted: usize,
    /// Persisted shots with a frame of every session camera.
    pub shots_complete: usize,
    /// Persisted shots missing at least one session camera.
    pub shots_incomplete: usize,
    /// Persisted shots not handed to processing because it was still busy
    /// (only with [`super::Backpressure::DropAfter`]); their raw frames are in
    /// the session, a replay processes them.
    pub shots_not_processed: usize,
    /// Shots whose views were processed.
    pub shots_processed: usize,
    /// Shots merged and handed to the sink.
    pub shots_merged: usize,
    /// False when frames were dropped because persistence could not keep up.
    pub persistence_kept_up: bool,
    /// The wall-clock backstop ([`super::wall_backstop`]) ended the run
    /// before the cameras had delivered the capture time: fewer shots than
    /// asked for (every delivered frame is still accounted for).
    pub backstop_hit: bool,
    /// Per camera, ascending by id.
    pub cameras: Vec<CameraReport>,
    /// The camera events recorded in the session, in order.
    pub camera_events: Vec<CameraEvent>,
    /// Per stage (camera threads first).
    pub stages: Vec<StageReport>,
    /// Per channel.
    pub queues: Vec<QueueReport>,
}

/// What happened to one camera's frames. Every received frame is counted
/// exactly once in `rejected`, `dropped`, `discarded`, `persisted`,
/// `after_limit` or `lost`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct CameraReport {
    /// Camera id.
    pub camera: u16,
    /// Frames the stream delivered.
    pub received: u64,
    /// Frames refused by the camera thread (wrong camera id, wrong size,
    /// timestamp not after the previous one).
    pub rejected: u64,
    /// Frames dropped because the channel to shot assembly stayed full
    /// (persistence could not keep up).
    pub dropped: u64,
    /// Frames shot assembly discarded: late for a shot that had already
    /// left, or a second frame of this camera for one shot
    /// ([`crate::acquire::ShotAssembler`]).
    pub discarded: u64,
    /// Frames in acknowledged shots.
    pub persisted: u64,
    /// Frames not persisted because the shot limit had been reached.
    pub after_limit: u64,
    /// Frames received but neither persisted nor counted above: in flight
    /// when a stage failed.
    pub lost: u64,
    /// How the camera's thread ended.
    pub end: CameraEnd,
}

/// How a camera thread ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum CameraEnd {
    /// The stream said `End`.
    Ended,
    /// The capture stopped (stop handle, duration, shot limit, or a failure
    /// elsewhere) while the stream was still delivering.
    Stopped,
    /// The stream returned an error: a `disconnected` camera event.
    Disconnected {
        /// The stream's error.
        reason: String,
    },
    /// The camera thread panicked.
    Panicked {
        /// The panic message.
        reason: String,
    },
}

/// Busy time of one stage.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageReport {
    /// `camera N`, `assembly`, `persist`, `process`, `merge`, `sink`.
    pub name: String,
    /// Items handled (frames, shots).
    pub items: u64,
    /// Total busy time (ms). For camera threads: the time from a frame's
    /// arrival to its hand-off (waiting for room included); elsewhere the
    /// work per item (waiting for the next item excluded).
    pub busy_total_ms: f64,
    /// Median busy time per item (ms; 0 without items).
    pub busy_median_ms: f64,
    /// Longest busy time of one item (ms).
    pub busy_max_ms: f64,
}

/// Occupancy of one channel, sampled by its receiver right after taking
/// each item: the number of items still waiting. A depth equal to the
/// capacity means the channel was full again at once (its producer was
/// waiting for room).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QueueReport {
    /// `frames` (cameras → assembly), `shots` (assembly → persist),
    /// `persisted` (persist → process), `views` (process → merge),
    /// `merged` (merge → sink).
    pub name: String,
    /// The channel's capacity (items).
    pub capacity: usize,
    /// Largest depth seen.
    pub max_depth: usize,
    /// Mean depth over the samples.
    pub mean_depth: f64,
    /// Number of samples (items received).
    pub samples: u64,
}

/// Busy-time samples of one stage.
#[derive(Debug, Default)]
pub(crate) struct StageTimer {
    samples: Vec<Duration>,
}

impl StageTimer {
    pub(crate) fn record(&mut self, busy: Duration) {
        self.samples.push(busy);
    }

    pub(crate) fn report(mut self, name: String) -> StageReport {
        self.samples.sort_unstable();
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let total: Duration = self.samples.iter().sum();
        StageReport {
            name,
            items: self.samples.len() as u64,
            busy_total_ms: ms(total),
            busy_median_ms: self
                .samples
                .get(self.samples.len() / 2)
                .map_or(0.0, |d| ms(*d)),
            busy_max_ms: self.samples.last().map_or(0.0, |d| ms(*d)),
        }
    }
}

/// Depth samples of one channel (shared by its receiver and the report).
#[derive(Debug)]
pub(crate) struct QueueGauge {
    name: &'static str,
    capacity: usize,
    max: AtomicUsize,
    sum: AtomicU64,
    samples: AtomicU64,
}

impl QueueGauge {
    pub(crate) fn new(name: &'static str, capacity: usize) -> QueueGauge {
        QueueGauge {
            name,
            capacity,
            max: AtomicUsize::new(0),
            sum: AtomicU64::new(0),
            samples: AtomicU64::new(0),
        }
    }

    /// Records the depth seen right after taking an item.
    pub(crate) fn sample(&self, depth: usize) {
        self.max.fetch_max(depth, Ordering::Relaxed);
        self.sum.fetch_add(depth as u64, Ordering::Relaxed);
        self.samples.fetch_add(1, Ordering::Relaxed);
    }

    pub(crate) fn report(&self) -> QueueReport {
        let samples = self.samples.load(Ordering::Relaxed);
        let sum = self.sum.load(Ordering::Relaxed);
        QueueReport {
            name: self.name.to_string(),
            capacity: self.capacity,
            max_depth: self.max.load(Ordering::Relaxed),
            mean_depth: if samples == 0 {
                0.0
            } else {
                sum as f64 / samples as f64
            },
            samples,
        }
    }
}

impl PipelineReport {
    /// Total frames dropped over all cameras.
    pub fn frames_dropped(&self) -> u64 {
        self.cameras.iter().map(|c| c.dropped).sum()
    }

    /// The report of camera `id`, if it had a stream.
    pub fn camera(&self, id: u16) -> Option<&CameraReport> {
        self.cameras.iter().find(|c| c.camera == id)
    }
}

impl fmt::Display for PipelineReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "capture from {} into {}: {} ({:.0} ms)",
            self.source,
            self.session_dir.display(),
            self.status,
            self.wall_time_ms
        )?;
        if !self.status_written {
            writeln!(
                f,
                "  the final status could not be written: session.json says `recording`; its listed shots are valid"
            )?;
        }
        write!(
            f,
            "  shots: {} persisted ({} complete, {} incomplete)",
            self.shots_persisted, self.shots_complete, self.shots_incomplete
        )?;
        if self.processing_enabled {
            write!(
                f,
                "; {} processed, {} merged",
                self.shots_processed, self.shots_merged
            )?;
            if self.shots_not_processed > 0 {
                write!(
                    f,
                    ", {} not processed (processing busy; replay the session to process them)",
                    self.shots_not_processed
                )?;
            }
        } else {
            write!(f, "; capture only, not processed")?;
        }
        writeln!(f)?;
        if !self.persistence_kept_up {
            writeln!(
                f,
                "  WARNING: persistence could not keep up: {} frame(s) dropped (see the per-camera counts and the session's dropped_frames events)",
                self.frames_dropped()
            )?;
        }
        if self.backstop_hit {
            writeln!(
                f,
                "  WARNING: the cameras delivered less than the capture time before the wall-clock backstop ({} shots in {:.1} s): a camera stalled or the machine could not keep up",
                self.shots_persisted,
                self.wall_time_ms / 1e3
            )?;
        }
        for c in &self.cameras {
            let end = match &c.end {
                CameraEnd::Ended => "stream ended".to_string(),
                CameraEnd::Stopped => "stopped".to_string(),
                CameraEnd::Disconnected { reason } => format!("disconnected: {reason}"),
                CameraEnd::Panicked { reason } => format!("thread panicked: {reason}"),
            };
            writeln!(
                f,
                "  camera {}: {} received, {} persisted, {} dropped, {} discarded late, {} rejected, {} after limit, {} lost; {end}",
                c.camera,
                c.received,
                c.persisted,
                c.dropped,
                c.discarded,
                c.rejected,
                c.after_limit,
                c.lost
            )?;
        }
        for e in &self.camera_events {
            let kind = match e.kind {
                CameraEventKind::Disconnected => "disconnected",
                CameraEventKind::Reconnected => "reconnected",
                CameraEventKind::Stalled => "stalled",
                CameraEventKind::DroppedFrames => "dropped frames",
            };
            writeln!(
                f,
                "  event: camera {} {kind} at shot {} ({} ns)",
                e.camera, e.at_shot, e.at_ns
            )?;
        }
        for s in &self.stages {
            writeln!(
                f,
                "  stage {}: {} items, busy {:.1} ms total, {:.2} ms median, {:.2} ms max",
                s.name, s.items, s.busy_total_ms, s.busy_median_ms, s.busy_max_ms
            )?;
        }
        for q in &self.queues {
            writeln!(
                f,
                "  queue {}: capacity {}, depth max {}, mean {:.2} over {} items",
                q.name, q.capacity, q.max_depth, q.mean_depth, q.samples
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timer_median_and_gauge_mean() {
        let mut t = StageTimer::default();
        for ms in [5, 1, 3] {
            t.record(Duration::from_millis(ms));
        }
        let r = t.report("persist".into());
        assert_eq!(r.items, 3);
        assert!((r.busy_median_ms - 3.0).abs() < 1e-9);
        assert!((r.busy_total_ms - 9.0).abs() < 1e-9);
        assert!((r.busy_max_ms - 5.0).abs() < 1e-9);
        let g = QueueGauge::new("frames", 4);
        g.sample(0);
        g.sample(3);
        let q = g.report();
        assert_eq!((q.max_depth, q.samples, q.capacity), (3, 2, 4));
        assert!((q.mean_depth - 1.5).abs() < 1e-12);
    }
}
