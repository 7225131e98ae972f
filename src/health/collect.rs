//! Bounded frame collection: every [`CameraStream`] polled in its own
//! thread (as the capture pipeline runs them) until it has
//! [`RigCheckOptions::max_frames`] frames, ends, fails, or runs out of time.
//!
//! Time bounds (wall clock): a stream without a first frame after
//! [`RigCheckOptions::first_frame_timeout`] is given up
//! ([`StreamEnd::NoFirstFrame`]); no stream is polled after
//! [`RigCheckOptions::max_duration`] ([`StreamEnd::TimedOut`]). Each poll
//! waits at most [`POLL_WAIT`] (and never past the deadline), and a stream
//! never blocks longer than its wait (acquire module contract), so
//! collection ends within the larger bound plus one poll wait.

use std::time::{Duration, Instant};

use super::RigCheckOptions;
use crate::acquire::{CameraStream, Frame, Poll};
use crate::io::depth_png::DepthImage;

/// Longest single wait of a poll: short enough that the deadlines are kept
/// to within 50 ms.
pub const POLL_WAIT: Duration = Duration::from_millis(50);

/// Why collection of one stream stopped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StreamEnd {
    /// It delivered `max_frames` frames.
    Enough,
    /// It ended normally (a replay ran out of frames).
    Ended,
    /// The collection time ran out after at least one frame.
    TimedOut,
    /// No frame came within the first-frame timeout.
    NoFirstFrame,
    /// The stream failed (disconnected, unreadable frame): the error text.
    Failed(String),
}

/// What one camera's stream delivered.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFrames {
    /// Camera id.
    pub camera: u16,
    /// Timestamps of the received frames (ns, the source's clock), in
    /// arrival order.
    pub timestamps_ns: Vec<u64>,
    /// Their sequence numbers (a gap is a dropped frame).
    pub sequences: Vec<u64>,
    /// The last frame received, kept for the floor check.
    pub last: Option<Frame>,
    /// The depth images of the last [`RECENT_FRAMES`] frames (oldest
    /// first; the last is `last`'s), for the drift check's mean floor.
    pub recent: Vec<DepthImage>,
    /// Why collection stopped.
    pub end: StreamEnd,
}

/// Depth images kept per camera for the drift check ([`CameraFrames::recent`]).
pub const RECENT_FRAMES: usize = 5;

fn collect_one(
    mut stream: Box<dyn CameraStream>,
    options: &RigCheckOptions,
    start: Instant,
) -> CameraFrames {
    let mut out = CameraFrames {
        camera: stream.camera(),
        timestamps_ns: Vec::new(),
        sequences: Vec::new(),
        last: None,
        recent: Vec::new(),
        end: StreamEnd::Enough,
    };
    let deadline = start + options.max_duration;
    let first_deadline = start + options.first_frame_timeout.min(options.max_duration);
    loop {
        if out.timestamps_ns.len() >= options.max_frames {
            out.end = StreamEnd::Enough;
            return out;
        }
        let now = Instant::now();
        let limit = if out.last.is_none() {
            first_deadline
        } else {
            deadline
        };
        if now >= limit {
            out.end = if out.last.is_none() {
                StreamEnd::NoFirstFrame
            } else {
                StreamEnd::TimedOut
            };
            return out;
        }
        match stream.poll(POLL_WAIT.min(limit - now)) {
            Ok(Poll::Frame(frame)) => {
                out.timestamps_ns.push(frame.timestamp_ns);
                out.sequences.push(frame.sequence);
                if out.recent.len() == RECENT_FRAMES {
                    out.recent.remove(0);
                }
                out.recent.push(frame.depth.clone());
                out.last = Some(frame);
            }
            Ok(Poll::Pending) => {}
            Ok(Poll::End) => {
                out.end = StreamEnd::Ended;
                return out;
            }
            Err(e) => {
                out.end = StreamEnd::Failed(e.to_string());
                return out;
            }
        }
    }
}

/// Collects frames from every stream, each in its own thread (module docs).
/// Returns one entry per stream, in the streams' order.
pub fn collect_frames(
    streams: Vec<Box<dyn CameraStream>>,
    options: &RigCheckOptions,
) -> Vec<CameraFrames> {
    let start = Instant::now();
    std::thread::scope(|scope| {
        let handles: Vec<(u16, _)> = streams
            .into_iter()
            .map(|s| {
                let camera = s.camera();
                (camera, scope.spawn(move || collect_one(s, options, start)))
            })
            .collect();
        handles
            .into_iter()
            .map(|(camera, h)| {
                h.join().unwrap_or_else(|_| CameraFrames {
                    camera,
                    timestamps_ns: Vec::new(),
                    sequences: Vec::new(),
                    last: None,
                    recent: Vec::new(),
                    end: StreamEnd::Failed("the stream's reader panicked".to_string()),
                })
            })
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::acquire::AcquireError;
    use crate::io::depth_png::DepthImage;

    /// Yields `frames` frames 10 ms apart, then `then`.
    struct Scripted {
        camera: u16,
        frames: u64,
        sent: u64,
        then: Result<Poll, String>,
    }

    impl CameraStream for Scripted {
        fn camera(&self) -> u16 {
            self.camera
        }
        fn poll(&mut self, wait: Duration) -> Result<Poll, AcquireError> {
            if self.sent < self.frames {
                self.sent += 1;
                return Ok(Poll::Frame(Frame {
                    camera: self.camera,
                    sequence: self.sent - 1,
                    timestamp_ns: self.sent * 10_000_000,
                    depth: DepthImage {
                        width: 1,
                        height: 1,
                        data: vec![1000],
                    },
                    color: None,
                }));
            }
            match &self.then {
                Ok(Poll::Pending) => {
                    std::thread::sleep(wait);
                    Ok(Poll::Pending)
                }
                Ok(p) => Ok(p.clone()),
                Err(reason) => Err(AcquireError::Disconnected {
                    camera: self.camera,
                    reason: reason.clone(),
                }),
            }
        }
    }

    fn scripted(camera: u16, frames: u64, then: Result<Poll, String>) -> Box<dyn CameraStream> {
        Box::new(Scripted {
            camera,
            frames,
            sent: 0,
            then,
        })
    }

    #[test]
    fn every_way_a_stream_stops_is_recorded_and_nothing_hangs() {
        let options = RigCheckOptions {
            max_frames: 5,
            max_duration: Duration::from_millis(400),
            first_frame_timeout: Duration::from_millis(200),
            ..RigCheckOptions::default()
        };
        let started = Instant::now();
        let got = collect_frames(
            vec![
                scripted(0, 9, Ok(Poll::End)),
                scripted(1, 2, Ok(Poll::End)),
                scripted(2, 0, Ok(Poll::Pending)),
                scripted(3, 3, Ok(Poll::Pending)),
                scripted(4, 1, Err("cable pulled".to_string())),
            ],
            &options,
        );
        let elapsed = started.elapsed();
        let ends: Vec<(u16, usize, StreamEnd)> = got
            .iter()
            .map(|c| (c.camera, c.timestamps_ns.len(), c.end.clone()))
            .collect();
        assert_eq!(
            ends,
            [
                (0, 5, StreamEnd::Enough),
                (1, 2, StreamEnd::Ended),
                (2, 0, StreamEnd::NoFirstFrame),
                (3, 3, StreamEnd::TimedOut),
                (
                    4,
                    1,
                    StreamEnd::Failed("camera 4: disconnected: cable pulled".to_string())
                ),
            ]
        );
        assert_eq!(got[0].sequences, [0, 1, 2, 3, 4]);
        assert_eq!(
            got[0].last.as_ref().map(|f| f.timestamp_ns),
            Some(50_000_000)
        );
        // Bounded by max_duration plus one poll wait (and scheduling slack).
        assert!(elapsed < Duration::from_millis(2000), "{elapsed:?}");
    }
}
