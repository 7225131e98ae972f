//! Scripted mock cameras for the pipeline tests: deterministic frames
//! (`depth_of`, `timestamp_of`), optional pacing, and injected faults
//! (disconnect, panic, stall, a corrupt frame), plus the checks every
//! pipeline test makes (bit-exact read-back, every frame accounted for, no
//! hang).

use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use scanbooth::acquire::{AcquireError, CameraStream, Frame, FrameSource, Poll};
use scanbooth::calib::Rig;
use scanbooth::calib::booth::booth6;
use scanbooth::io::depth_png::DepthImage;
use scanbooth::io::session::Session;
use scanbooth::pipeline::{AssemblyOptions, PipelineOptions, PipelineReport};

pub const W: u32 = 32;
pub const H: u32 = 24;
/// 30 fps.
pub const PERIOD_NS: u64 = 33_333_333;

pub fn rig() -> Rig {
    booth6(W, H)
}

pub fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The frame camera `camera` delivers as its `sequence`th: depths 0.6-3.6 m
/// in mm, a few zeros, different for every camera and frame.
pub fn depth_of(camera: u16, sequence: u64) -> DepthImage {
    let data = (0..u64::from(W * H))
        .map(|i| {
            let h = splitmix((u64::from(camera) << 48) ^ (sequence << 20) ^ i);
            if h.is_multiple_of(17) {
                0
            } else {
                600 + (h % 3000) as u16
            }
        })
        .collect();
    DepthImage::from_data(W, H, data).unwrap()
}

/// Capture time of a frame: 30 fps, cameras 0.1 ms apart.
pub fn timestamp_of(camera: u16, sequence: u64) -> u64 {
    1_000_000 + sequence * PERIOD_NS + u64::from(camera) * 100_000
}

/// A scripted camera: `frames` frames (None: endless), optionally paced
/// at one frame per `pace` of wall-clock time, failing at frame `fail_at`.
pub struct MockCamera {
    pub camera: u16,
    pub next: u64,
    pub frames: Option<u64>,
    pub fail_at: Option<u64>,
    pub panic_at: Option<u64>,
    pub pace: Option<Duration>,
    pub started: Option<Instant>,
    /// Before frame k, block for this long (a stalled device).
    pub stall_at: Option<(u64, Duration)>,
    /// Frame k is delivered with the wrong size (a corrupt frame; the
    /// pipeline must reject it and go on).
    pub corrupt_at: Option<u64>,
    stalled: bool,
    corrupted: bool,
}

impl MockCamera {
    pub fn new(camera: u16, frames: Option<u64>, pace: Option<Duration>) -> MockCamera {
        MockCamera {
            camera,
            next: 0,
            frames,
            fail_at: None,
            panic_at: None,
            pace,
            started: None,
            stall_at: None,
            corrupt_at: None,
            stalled: false,
            corrupted: false,
        }
    }
}

impl CameraStream for MockCamera {
    fn camera(&self) -> u16 {
        self.camera
    }

    fn poll(&mut self, wait: Duration) -> Result<Poll, AcquireError> {
        if self.fail_at == Some(self.next) {
            return Err(AcquireError::Disconnected {
                camera: self.camera,
                reason: "USB cable pulled".to_string(),
            });
        }
        if self.panic_at == Some(self.next) {
            panic!("driver bug in camera {}", self.camera);
        }
        if let Some((k, d)) = self.stall_at
            && k == self.next
            && !self.stalled
        {
            self.stalled = true;
            thread::sleep(d);
        }
        if self.corrupt_at == Some(self.next) && !self.corrupted {
            // Delivered in place of frame k, with k's timestamp minus 1 ns:
            // refused for its size; frame k follows.
            self.corrupted = true;
            return Ok(Poll::Frame(Frame {
                camera: self.camera,
                sequence: self.next,
                timestamp_ns: timestamp_of(self.camera, self.next) - 1,
                depth: DepthImage::from_data(W / 2, H, vec![1000; (W / 2 * H) as usize]).unwrap(),
                color: None,
            }));
        }
        if self.frames.is_some_and(|n| self.next >= n) {
            return Ok(Poll::End);
        }
        if let Some(pace) = self.pace {
            let started = *self.started.get_or_insert_with(Instant::now);
            let due = started + pace * self.next as u32;
            let now = Instant::now();
            if due > now {
                let sleep = (due - now).min(wait);
                thread::sleep(sleep);
                if Instant::now() < due {
                    return Ok(Poll::Pending);
                }
            }
        }
        let sequence = self.next;
        self.next += 1;
        Ok(Poll::Frame(Frame {
            camera: self.camera,
            sequence,
            timestamp_ns: timestamp_of(self.camera, sequence),
            depth: depth_of(self.camera, sequence),
            color: None,
        }))
    }
}

pub struct MockSource {
    pub cameras: Vec<MockCamera>,
}

impl MockSource {
    pub fn six(frames: Option<u64>, pace: Option<Duration>) -> MockSource {
        MockSource {
            cameras: (0..6).map(|c| MockCamera::new(c, frames, pace)).collect(),
        }
    }
}

impl FrameSource for MockSource {
    fn describe(&self) -> String {
        format!("mock {} cameras", self.cameras.len())
    }

    fn into_streams(self: Box<Self>) -> Result<Vec<Box<dyn CameraStream>>, AcquireError> {
        Ok(self
            .cameras
            .into_iter()
            .map(|c| Box::new(c) as Box<dyn CameraStream>)
            .collect())
    }
}

/// Options for tests: the assembler waits long for a camera (a busy test
/// machine must not turn into incomplete shots).
pub fn options() -> PipelineOptions {
    PipelineOptions {
        assembly: AssemblyOptions {
            timeout: Duration::from_secs(10),
            ..AssemblyOptions::default()
        },
        ..PipelineOptions::default()
    }
}

/// Every frame of every shot of the session equals what the mock camera
/// delivered as that frame (bit-exact), and timestamps match.
pub fn assert_frames_bit_exact(session: &Session) {
    for shot in &session.manifest().shots {
        for entry in &shot.frames {
            let sequence = (entry.timestamp_ns - timestamp_of(entry.camera, 0)) / PERIOD_NS;
            assert_eq!(entry.timestamp_ns, timestamp_of(entry.camera, sequence));
            let frame = session.frame(shot.index, entry.camera).unwrap();
            assert_eq!(
                frame,
                depth_of(entry.camera, sequence),
                "shot {} camera {}",
                shot.index,
                entry.camera
            );
        }
    }
}

/// Every received frame is counted once.
pub fn assert_accounted(report: &PipelineReport) {
    for c in &report.cameras {
        assert_eq!(
            c.received,
            c.rejected + c.dropped + c.discarded + c.persisted + c.after_limit + c.lost,
            "{c:?}"
        );
    }
}

/// Runs `f` in a thread and fails the test if it takes longer than
/// `limit` (a hang), instead of asserting on timing.
pub fn within<T: Send + 'static>(limit: Duration, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(limit) {
        Ok(v) => v,
        Err(e) => panic!("the pipeline did not finish within {limit:?} ({e:?}): it hangs"),
    }
}
