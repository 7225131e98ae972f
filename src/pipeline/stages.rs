//! The stage bodies: each runs in its own thread, reads one channel and
//! writes the next. A stage ends when its input disconnects (or, for camera
//! threads, when the capture should stop); its output sender is dropped
//! with it, which ends the next stage.

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, SendTimeoutError, Sender};
use rayon::prelude::*;

use super::assemble::Assemble;
use super::merge::{MergeStage, MergedShot, ShotSink};
use super::report::{CameraEnd, QueueGauge, StageTimer};
use super::stop::StopHandle;
use super::{Backpressure, PipelineOptions};
use crate::acquire::AssembledShot;
use crate::acquire::{CameraStream, Frame, Poll};
use crate::calib::{Camera, Rig};
use crate::depth::{ProcessedView, process_view};
use crate::io::session::{CameraEvent, CameraEventKind, SessionWriter, ShotFrame};

/// Shared state of a run: stop requests, the first failure, limits.
#[derive(Debug)]
pub(crate) struct Control {
    stop: StopHandle,
    /// Capture time per camera (ns of frame timestamps).
    capture_ns: Option<u64>,
    /// Wall-clock backstop.
    deadline: Option<Instant>,
    failed: AtomicBool,
    failure: Mutex<Option<String>>,
    limit: AtomicBool,
    /// The wall-clock backstop ended the run before the capture time.
    backstop: AtomicBool,
}

impl Control {
    pub(crate) fn new(stop: StopHandle, start: Instant, duration: Option<Duration>) -> Control {
        Control {
            stop,
            capture_ns: duration.map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)),
            deadline: duration.map(|d| start + super::wall_backstop(d)),
            failed: AtomicBool::new(false),
            failure: Mutex::new(None),
            limit: AtomicBool::new(false),
            backstop: AtomicBool::new(false),
        }
    }

    /// Records a failure (only the first reason is kept) and stops the run.
    pub(crate) fn fail(&self, reason: String) {
        let mut slot = self.failure.lock().unwrap_or_else(PoisonError::into_inner);
        if slot.is_none() {
            *slot = Some(reason);
        }
        self.failed.store(true, Ordering::SeqCst);
    }

    pub(crate) fn failed(&self) -> bool {
        self.failed.load(Ordering::SeqCst)
    }

    pub(crate) fn failure(&self) -> Option<String> {
        self.failure
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// A normal end was reached (shot count).
    pub(crate) fn reach_limit(&self) {
        self.limit.store(true, Ordering::SeqCst);
    }

    pub(crate) fn limit_reached(&self) -> bool {
        self.limit.load(Ordering::SeqCst)
    }

    /// Whether the wall-clock backstop, not the capture time or the shot
    /// count, ended the run (the cameras delivered less than the capture
    /// time in [`super::wall_backstop`] of wall time).
    pub(crate) fn backstop_hit(&self) -> bool {
        self.backstop.load(Ordering::SeqCst)
    }

    /// Whether a shot stamped `timestamp_ns` lies after the capture time of
    /// a run whose first shot was stamped `first_ns`.
    pub(crate) fn capture_time_over(&self, first_ns: u64, timestamp_ns: u64) -> bool {
        self.capture_ns
            .is_some_and(|d| timestamp_ns.saturating_sub(first_ns) >= d)
    }

    /// Whether camera threads should stop polling.
    pub(crate) fn should_stop(&self) -> bool {
        if self.deadline.is_some_and(|d| Instant::now() >= d) && !self.limit_reached() {
            self.backstop.store(true, Ordering::SeqCst);
            self.reach_limit();
        }
        self.stop.is_requested() || self.failed() || self.limit_reached()
    }
}

/// Runs `body` catching a panic: the panic fails the run with `stage`'s
/// name and the message, and is returned as the message. Whatever `body`
/// owns (channel ends) is dropped while unwinding, so neighbours see a
/// disconnection instead of waiting.
pub(crate) fn guarded(ctl: &Control, stage: &str, body: impl FnOnce()) -> Option<String> {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(()) => None,
        Err(payload) => {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "non-string panic payload".to_string());
            ctl.fail(format!("{stage} stage panicked: {message}"));
            Some(message)
        }
    }
}

/// A run of consecutive frames one camera dropped.
#[derive(Debug, Clone, Copy)]
pub(crate) struct DropEpisode {
    camera: u16,
    first_ns: u64,
}

/// Camera threads → assembly.
#[derive(Debug)]
pub(crate) enum CameraMsg {
    /// A frame, with the drop episode that ended just before it.
    Frame {
        frame: Frame,
        dropped_before: Option<DropEpisode>,
    },
    /// A drop episode at the end of a stream.
    Dropped(DropEpisode),
    /// The stream failed after its frame `last_sequence` was handed on.
    Gone {
        camera: u16,
        at_ns: u64,
        last_sequence: Option<u64>,
    },
}

/// Assembly → persist.
#[derive(Debug)]
pub(crate) enum PersistMsg {
    Shot(AssembledShot),
    Event {
        camera: u16,
        kind: CameraEventKind,
        at_ns: u64,
    },
}

/// Persist → process: an acknowledged shot.
#[derive(Debug)]
pub(crate) struct PersistedShot {
    pub(crate) index: usize,
    pub(crate) shot: AssembledShot,
}

/// Process → merge.
#[derive(Debug)]
pub(crate) struct ProcessedShot {
    pub(crate) index: usize,
    pub(crate) views: Vec<ProcessedView>,
}

/// What a camera thread counted.
#[derive(Debug)]
pub(crate) struct CameraOutcome {
    pub(crate) camera: u16,
    pub(crate) received: u64,
    pub(crate) rejected: u64,
    pub(crate) dropped: u64,
    pub(crate) end: CameraEnd,
    pub(crate) timer: StageTimer,
}

impl CameraOutcome {
    pub(crate) fn new(camera: u16) -> CameraOutcome {
        CameraOutcome {
            camera,
            received: 0,
            rejected: 0,
            dropped: 0,
            end: CameraEnd::Stopped,
            timer: StageTimer::default(),
        }
    }
}

enum Delivery {
    Sent,
    Dropped(Box<CameraMsg>),
    Gone,
}

/// Sends with the backpressure policy. `Block` retries until sent, the
/// receiver is gone, or the run failed (then the message is lost, counted
/// by the final accounting).
fn deliver<T>(
    tx: &Sender<T>,
    msg: T,
    policy: Backpressure,
    tick: Duration,
    ctl: &Control,
) -> Result<(), Option<T>> {
    match policy {
        Backpressure::DropAfter(wait) => match tx.send_timeout(msg, wait) {
            Ok(()) => Ok(()),
            Err(SendTimeoutError::Timeout(m)) => Err(Some(m)),
            Err(SendTimeoutError::Disconnected(_)) => Err(None),
        },
        Backpressure::Block => {
            let mut msg = msg;
            loop {
                match tx.send_timeout(msg, tick) {
                    Ok(()) => return Ok(()),
                    Err(SendTimeoutError::Timeout(m)) => {
                        if ctl.failed() {
                            return Err(None);
                        }
                        msg = m;
                    }
                    Err(SendTimeoutError::Disconnected(_)) => return Err(None),
                }
            }
        }
    }
}

fn deliver_frame(
    tx: &Sender<CameraMsg>,
    msg: CameraMsg,
    options: &PipelineOptions,
    ctl: &Control,
) -> Delivery {
    match deliver(tx, msg, options.backpressure, options.poll_wait, ctl) {
        Ok(()) => Delivery::Sent,
        Err(Some(m)) => Delivery::Dropped(Box::new(m)),
        Err(None) => Delivery::Gone,
    }
}

/// Why a frame is refused, if it is.
fn frame_problem(frame: &Frame, camera: &Camera, last_ns: Option<u64>) -> Option<&'static str> {
    let d = &frame.depth;
    if frame.camera != camera.id {
        Some("camera id differs from the stream's")
    } else if (d.width, d.height) != (camera.width, camera.height)
        || d.data.len() as u64 != u64::from(d.width) * u64::from(d.height)
    {
        Some("depth size differs from the camera's")
    } else if last_ns.is_some_and(|l| frame.timestamp_ns <= l) {
        Some("timestamp not after the previous frame's")
    } else {
        None
    }
}

/// One camera thread: poll → check → send, until the stream ends, fails,
/// or the run should stop.
pub(crate) fn camera_stage(
    mut stream: Box<dyn CameraStream>,
    camera: &Camera,
    tx: Sender<CameraMsg>,
    options: &PipelineOptions,
    ctl: &Control,
    out: &mut CameraOutcome,
) {
    let mut last_ns: Option<u64> = None;
    let mut last_sent: Option<u64> = None;
    let mut episode: Option<DropEpisode> = None;
    loop {
        if ctl.should_stop() {
            out.end = CameraEnd::Stopped;
            break;
        }
        let frame = match stream.poll(options.poll_wait) {
            Ok(Poll::Pending) => continue,
            Ok(Poll::End) => {
                out.end = CameraEnd::Ended;
                break;
            }
            Err(e) => {
                out.end = CameraEnd::Disconnected {
                    reason: e.to_string(),
                };
                if let Some(ep) = episode.take() {
                    let _ = tx.send(CameraMsg::Dropped(ep));
                }
                // Blocking send: assembly drains until every camera is gone.
                let _ = tx.send(CameraMsg::Gone {
                    camera: camera.id,
                    at_ns: last_ns.unwrap_or(0),
                    last_sequence: last_sent,
                });
                return;
            }
            Ok(Poll::Frame(frame)) => frame,
        };
        let started = Instant::now();
        out.received += 1;
        if frame_problem(&frame, camera, last_ns).is_some() {
            out.rejected += 1;
            continue;
        }
        last_ns = Some(frame.timestamp_ns);
        let timestamp_ns = frame.timestamp_ns;
        let sequence = frame.sequence;
        let msg = CameraMsg::Frame {
            frame,
            dropped_before: episode.take(),
        };
        match deliver_frame(&tx, msg, options, ctl) {
            Delivery::Sent => last_sent = Some(sequence),
            Delivery::Dropped(msg) => {
                out.dropped += 1;
                let before = match *msg {
                    CameraMsg::Frame { dropped_before, .. } => dropped_before,
                    _ => None,
                };
                episode = Some(before.unwrap_or(DropEpisode {
                    camera: camera.id,
                    first_ns: timestamp_ns,
                }));
            }
            Delivery::Gone => {
                out.end = CameraEnd::Stopped;
                return;
            }
        }
        out.timer.record(started.elapsed());
    }
    if let Some(ep) = episode {
        let _ = tx.send(CameraMsg::Dropped(ep));
    }
}

fn dropped_event(ep: DropEpisode) -> PersistMsg {
    PersistMsg::Event {
        camera: ep.camera,
        kind: CameraEventKind::DroppedFrames,
        at_ns: ep.first_ns,
    }
}

/// A `disconnected` event held back until the shot holding the camera's
/// last frame has gone out, so its `at_shot` is the first shot without it.
struct Deferred {
    camera: u16,
    last_sequence: u64,
    event: PersistMsg,
}

/// Appends `shots` to `out`, each followed by the deferred events it
/// releases; `routed` keeps the last routed frame sequence per camera.
fn route(
    shots: Vec<AssembledShot>,
    out: &mut Vec<PersistMsg>,
    deferred: &mut Vec<Deferred>,
    routed: &mut BTreeMap<u16, u64>,
) {
    for shot in shots {
        for f in &shot.frames {
            routed.insert(f.camera, f.sequence);
        }
        let releases = |d: &Deferred| {
            shot.frames
                .iter()
                .any(|f| f.camera == d.camera && f.sequence == d.last_sequence)
        };
        let (released, kept): (Vec<Deferred>, Vec<Deferred>) =
            std::mem::take(deferred).into_iter().partition(releases);
        *deferred = kept;
        out.push(PersistMsg::Shot(shot));
        out.extend(released.into_iter().map(|d| d.event));
    }
}

/// Shot assembly: frames in, shots (and camera events, in order) out.
pub(crate) fn assembly_stage(
    rx: Receiver<CameraMsg>,
    tx: Sender<PersistMsg>,
    assembler: &mut dyn Assemble,
    tick: Duration,
    gauge: &QueueGauge,
    timer: &mut StageTimer,
) {
    let mut deferred: Vec<Deferred> = Vec::new();
    let mut routed: BTreeMap<u16, u64> = BTreeMap::new();
    // The assembler's clock stands still while this stage is blocked
    // handing shots to persistence: the frames that pile up meanwhile are
    // late because of us, not because a camera stalled, so that time must
    // not count towards a shot's timeout (a slow disk under blocking
    // backpressure would otherwise turn into incomplete shots).
    let mut blocked = Duration::ZERO;
    let clock = |blocked: Duration| {
        let now = Instant::now();
        now.checked_sub(blocked).unwrap_or(now)
    };
    loop {
        let mut out: Vec<PersistMsg> = Vec::new();
        let started = clock(blocked);
        let last = match rx.recv_timeout(tick) {
            Ok(msg) => {
                gauge.sample(rx.len());
                let timed = Instant::now();
                let started = clock(blocked);
                let shots = match msg {
                    CameraMsg::Frame {
                        frame,
                        dropped_before,
                    } => {
                        out.extend(dropped_before.map(dropped_event));
                        assembler.push(frame, started)
                    }
                    CameraMsg::Dropped(ep) => {
                        out.push(dropped_event(ep));
                        Vec::new()
                    }
                    CameraMsg::Gone {
                        camera,
                        at_ns,
                        last_sequence,
                    } => {
                        let event = PersistMsg::Event {
                            camera,
                            kind: CameraEventKind::Disconnected,
                            at_ns,
                        };
                        match last_sequence {
                            // The shot with its last frame has already gone
                            // out: the event belongs right here.
                            Some(last_sequence)
                                if routed.get(&camera).is_some_and(|&r| r >= last_sequence) =>
                            {
                                out.push(event)
                            }
                            Some(last_sequence) => deferred.push(Deferred {
                                camera,
                                last_sequence,
                                event,
                            }),
                            None => out.push(event),
                        }
                        assembler.camera_gone(camera, started)
                    }
                };
                route(shots, &mut out, &mut deferred, &mut routed);
                timer.record(timed.elapsed());
                false
            }
            Err(RecvTimeoutError::Timeout) => {
                route(
                    assembler.poll(started),
                    &mut out,
                    &mut deferred,
                    &mut routed,
                );
                false
            }
            Err(RecvTimeoutError::Disconnected) => {
                route(assembler.finish(), &mut out, &mut deferred, &mut routed);
                // An assembler that discarded a camera's last frame: the
                // event still goes in, last.
                out.extend(deferred.drain(..).map(|d| d.event));
                true
            }
        };
        let sending = Instant::now();
        for msg in out {
            // Blocking: persist either takes it or is gone (then so are we).
            if tx.send(msg).is_err() {
                return;
            }
        }
        blocked += sending.elapsed();
        if last {
            return;
        }
    }
}

/// What the persist stage counted.
#[derive(Debug, Default)]
pub(crate) struct PersistOutcome {
    /// Frames not persisted because the shot limit was reached, per camera.
    pub(crate) after_limit: BTreeMap<u16, u64>,
    /// Persisted shots not handed to processing (busy).
    pub(crate) not_processed: usize,
    pub(crate) timer: StageTimer,
}

/// Persist: every shot is acknowledged by the writer before it moves on.
pub(crate) fn persist_stage(
    rx: Receiver<PersistMsg>,
    tx: Option<Sender<PersistedShot>>,
    writer: &mut SessionWriter,
    options: &PipelineOptions,
    ctl: &Control,
    gauge: &QueueGauge,
    out: &mut PersistOutcome,
) {
    let mut tx = tx;
    let batch_max = options.group_commit.max(1);
    // A message taken from the queue while filling a batch that must wait
    // for the batch's commit (an event keeps its place in the order).
    let mut held: Option<PersistMsg> = None;
    let mut first_shot_ns: Option<u64> = None;
    loop {
        let msg = match held.take() {
            Some(m) => m,
            None => match rx.recv() {
                Ok(m) => m,
                Err(_) => return,
            },
        };
        gauge.sample(rx.len());
        match msg {
            PersistMsg::Event {
                camera,
                kind,
                at_ns,
            } => {
                let event = CameraEvent {
                    camera,
                    kind,
                    at_shot: writer.manifest().shots.len(),
                    at_ns,
                };
                if let Err(e) = writer.add_camera_event(event) {
                    ctl.fail(format!("persist: recording a camera event: {e}"));
                    return;
                }
            }
            PersistMsg::Shot(first) => {
                // The batch: this shot plus the shots already waiting.
                let mut batch = vec![first];
                while batch.len() < batch_max {
                    match rx.try_recv() {
                        Ok(PersistMsg::Shot(s)) => batch.push(s),
                        Ok(other) => {
                            held = Some(other);
                            break;
                        }
                        Err(_) => break,
                    }
                }
                batch.retain(|s| !s.frames.is_empty());
                let acknowledged = writer.manifest().shots.len();
                let mut room = options
                    .max_shots
                    .map_or(usize::MAX, |n| n.saturating_sub(acknowledged));
                // Capture time: the shots stamped within `duration` of the
                // first shot; the first one after it ends the run.
                if let Some(first) = batch.first() {
                    let origin = *first_shot_ns.get_or_insert(first.reference_ns);
                    if let Some(k) = batch
                        .iter()
                        .position(|s| ctl.capture_time_over(origin, s.reference_ns))
                    {
                        room = room.min(k);
                        ctl.reach_limit();
                    }
                }
                for shot in batch.iter().skip(room) {
                    for f in &shot.frames {
                        *out.after_limit.entry(f.camera).or_default() += 1;
                    }
                }
                batch.truncate(room);
                if batch.is_empty() {
                    continue;
                }
                let started = Instant::now();
                let frames: Vec<Vec<ShotFrame<'_>>> = batch
                    .iter()
                    .map(|shot| {
                        shot.frames
                            .iter()
                            .map(|f| ShotFrame {
                                camera: f.camera,
                                depth: &f.depth,
                                color: f.color.as_ref(),
                                timestamp_ns: f.timestamp_ns,
                            })
                            .collect()
                    })
                    .collect();
                let refs: Vec<&[ShotFrame<'_>]> = frames.iter().map(Vec::as_slice).collect();
                let range = match writer.add_shots(&refs) {
                    Ok(range) => range,
                    Err(e) => {
                        let last = acknowledged + batch.len() - 1;
                        let which = if batch.len() == 1 {
                            format!("shot {acknowledged}")
                        } else {
                            format!("shots {acknowledged}-{last}")
                        };
                        ctl.fail(format!("persist: {which}: {e}"));
                        return;
                    }
                };
                drop(refs);
                drop(frames);
                // The timer counts shots: one record per shot, each the
                // batch's time shared out.
                let per_shot = started.elapsed() / batch.len() as u32;
                for _ in 0..batch.len() {
                    out.timer.record(per_shot);
                }
                if options.max_shots.is_some_and(|n| range.end >= n) {
                    ctl.reach_limit();
                }
                // Persistence never waits for processing in drop mode: the
                // raw frames are safe on disk, a shot processing cannot take
                // now is counted (`shots_not_processed`) and can be replayed.
                let to_processing = match options.backpressure {
                    Backpressure::DropAfter(_) => Backpressure::DropAfter(Duration::ZERO),
                    Backpressure::Block => Backpressure::Block,
                };
                for (index, shot) in range.zip(batch) {
                    if let Some(sender) = &tx {
                        let msg = PersistedShot { index, shot };
                        match deliver(sender, msg, to_processing, options.poll_wait, ctl) {
                            Ok(()) => {}
                            Err(Some(_)) => out.not_processed += 1,
                            // Processing is gone (it failed): keep persisting.
                            Err(None) => tx = None,
                        }
                    }
                }
            }
        }
    }
}

/// Processing: every view of a shot through `process_view`, in parallel.
pub(crate) fn process_stage(
    rx: Receiver<PersistedShot>,
    tx: Sender<ProcessedShot>,
    rig: &Rig,
    options: &PipelineOptions,
    ctl: &Control,
    gauge: &QueueGauge,
    timer: &mut StageTimer,
) {
    for msg in rx.iter() {
        gauge.sample(rx.len());
        let started = Instant::now();
        let views: Result<Vec<ProcessedView>, String> = msg
            .shot
            .frames
            .par_iter()
            .map(|f| {
                let camera = rig
                    .camera(f.camera)
                    .ok_or_else(|| format!("camera {} is not in the rig", f.camera))?;
                process_view(
                    &f.depth,
                    camera,
                    &rig.volume,
                    &rig.floor,
                    &options.process_options,
                )
                .map_err(|e| e.to_string())
            })
            .collect();
        let views = match views {
            Ok(v) => v,
            Err(e) => {
                ctl.fail(format!("process: shot {}: {e}", msg.index));
                return;
            }
        };
        timer.record(started.elapsed());
        let next = ProcessedShot {
            index: msg.index,
            views,
        };
        if tx.send(next).is_err() {
            return;
        }
    }
}

/// Merge: the pluggable [`MergeStage`].
pub(crate) fn merge_stage(
    rx: Receiver<ProcessedShot>,
    tx: Sender<(usize, MergedShot)>,
    rig: &Rig,
    merge: &mut dyn MergeStage,
    ctl: &Control,
    gauge: &QueueGauge,
    timer: &mut StageTimer,
) {
    for msg in rx.iter() {
        gauge.sample(rx.len());
        let started = Instant::now();
        let merged = match merge.merge(rig, msg.views) {
            Ok(m) => m,
            Err(e) => {
                ctl.fail(format!("merge: shot {}: {e}", msg.index));
                return;
            }
        };
        timer.record(started.elapsed());
        if tx.send((msg.index, merged)).is_err() {
            return;
        }
    }
}

/// Sink: the pluggable [`ShotSink`].
pub(crate) fn sink_stage(
    rx: Receiver<(usize, MergedShot)>,
    sink: &mut dyn ShotSink,
    ctl: &Control,
    gauge: &QueueGauge,
    timer: &mut StageTimer,
) {
    for (index, merged) in rx.iter() {
        gauge.sample(rx.len());
        let started = Instant::now();
        if let Err(e) = sink.accept(index, merged) {
            ctl.fail(format!("sink: shot {index}: {e}"));
            return;
        }
        timer.record(started.elapsed());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::booth::booth6;
    use crate::io::depth_png::DepthImage;

    fn frame(camera: u16, sequence: u64, timestamp_ns: u64, w: u32, h: u32) -> Frame {
        Frame {
            camera,
            sequence,
            timestamp_ns,
            depth: DepthImage::new(w, h),
            color: None,
        }
    }

    #[test]
    fn frames_of_another_camera_size_or_time_are_refused() {
        let rig = booth6(8, 6);
        let cam = &rig.cameras[1];
        assert_eq!(frame_problem(&frame(1, 0, 5, 8, 6), cam, Some(4)), None);
        assert_eq!(
            frame_problem(&frame(0, 0, 5, 8, 6), cam, None),
            Some("camera id differs from the stream's")
        );
        assert_eq!(
            frame_problem(&frame(1, 0, 5, 6, 8), cam, None),
            Some("depth size differs from the camera's")
        );
        let mut short = frame(1, 0, 5, 8, 6);
        short.depth.data.pop();
        assert_eq!(
            frame_problem(&short, cam, None),
            Some("depth size differs from the camera's")
        );
        assert_eq!(
            frame_problem(&frame(1, 0, 5, 8, 6), cam, Some(5)),
            Some("timestamp not after the previous frame's")
        );
    }

    fn shot(frames: &[(u16, u64)]) -> AssembledShot {
        AssembledShot {
            frames: frames.iter().map(|&(c, s)| frame(c, s, s, 1, 1)).collect(),
            missing: Vec::new(),
            complete: true,
            reference_ns: 0,
        }
    }

    #[test]
    fn a_deferred_disconnect_follows_the_shot_with_the_cameras_last_frame() {
        let mut deferred = vec![Deferred {
            camera: 2,
            last_sequence: 7,
            event: PersistMsg::Event {
                camera: 2,
                kind: CameraEventKind::Disconnected,
                at_ns: 99,
            },
        }];
        let mut out = Vec::new();
        let mut routed = BTreeMap::new();
        route(
            vec![
                shot(&[(1, 6), (2, 6)]),
                shot(&[(1, 7), (2, 7)]),
                shot(&[(1, 8)]),
            ],
            &mut out,
            &mut deferred,
            &mut routed,
        );
        assert_eq!(routed, BTreeMap::from([(1, 8), (2, 7)]));
        let order: Vec<&str> = out
            .iter()
            .map(|m| match m {
                PersistMsg::Shot(_) => "shot",
                PersistMsg::Event { .. } => "event",
            })
            .collect();
        assert_eq!(order, ["shot", "shot", "event", "shot"]);
        assert!(deferred.is_empty());
    }

    #[test]
    fn first_failure_is_kept_and_stops_the_run() {
        let ctl = Control::new(StopHandle::new(), Instant::now(), None);
        assert!(!ctl.should_stop());
        ctl.fail("persist: disk full".into());
        ctl.fail("merge: later".into());
        assert!(ctl.should_stop());
        assert_eq!(ctl.failure().as_deref(), Some("persist: disk full"));
        let msg = guarded(&ctl, "sink", || panic!("nope"));
        assert_eq!(msg.as_deref(), Some("nope"));
        // A capture of 1 s: a camera ends at the frame stamped 1 s after its
        // first; the wall-clock backstop (4 s) is not reached.
        let ctl = Control::new(
            StopHandle::new(),
            Instant::now(),
            Some(Duration::from_secs(1)),
        );
        assert!(!ctl.capture_time_over(5_000_000_000, 5_999_999_999));
        assert!(ctl.capture_time_over(5_000_000_000, 6_000_000_000));
        assert!(!ctl.should_stop());
        let past = Instant::now() - Duration::from_secs(5);
        let ctl = Control::new(StopHandle::new(), past, Some(Duration::from_secs(1)));
        assert!(ctl.should_stop());
        assert!(ctl.limit_reached());
        assert!(ctl.backstop_hit());
        assert_eq!(ctl.failure(), None);
        // A run that reached its shot count before the backstop: not a cut.
        let ctl = Control::new(StopHandle::new(), past, Some(Duration::from_secs(1)));
        ctl.reach_limit();
        assert!(ctl.should_stop());
        assert!(!ctl.backstop_hit());
    }
}
