//! The threaded capture pipeline against scripted mock cameras: nothing
//! lost, camera errors, slow and failing storage, stop, failing merge.

use std::io;
use std::time::Duration;

use scanbooth::calib::Rig;
use scanbooth::depth::ProcessedView;
use scanbooth::io::atomic::FaultyStorage;
use scanbooth::io::session::{CameraEventKind, Session, SessionStatus, SessionWriter};
use scanbooth::pipeline::{
    Backpressure, Capacities, CollectSink, ConcatMerge, MergeStage, MergedShot, NullSink,
    PipelineOptions, PipelineReport, ShotSink, StageError, StopHandle, run_capture,
    run_capture_into, shot_assembler,
};

mod common;
use common::mock::*;

#[test]
fn six_cameras_five_seconds_every_frame_persisted_bit_exact() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s1");
    let frames = 150; // 30 fps × 5 s, delivered as fast as possible
    let opts = PipelineOptions {
        backpressure: Backpressure::Block,
        ..options()
    };
    let mut sink = CollectSink::default();
    let report = run_capture(
        Box::new(MockSource::six(Some(frames), None)),
        &rig(),
        &dir,
        &opts,
        &mut ConcatMerge,
        &mut sink,
    )
    .unwrap();
    eprintln!("{report}");
    assert_eq!(report.status, SessionStatus::Complete, "{report}");
    assert!(report.status_written);
    assert_eq!(report.shots_persisted, 150);
    assert_eq!(report.shots_complete, 150);
    assert_eq!(report.shots_processed, 150);
    assert_eq!(report.shots_merged, 150);
    assert!(report.persistence_kept_up);
    assert_eq!(report.cameras.len(), 6);
    for c in &report.cameras {
        assert_eq!(
            (c.received, c.persisted, c.dropped, c.lost, c.rejected),
            (150, 150, 0, 0, 0)
        );
    }
    assert_accounted(&report);
    assert!(report.camera_events.is_empty());
    // The sink saw every shot once, in order, each merged from six views.
    let indices: Vec<usize> = sink.shots.iter().map(|(i, _)| *i).collect();
    assert_eq!(indices, (0..150).collect::<Vec<_>>());
    for (_, merged) in &sink.shots {
        assert_eq!(merged.camera_to_world.len(), 6);
        assert!(merged.missing.is_empty());
    }

    let session = Session::open(&dir).unwrap();
    assert_eq!(session.manifest().status, SessionStatus::Complete);
    assert_eq!(session.shot_count(), 150);
    for (i, shot) in session.manifest().shots.iter().enumerate() {
        assert!(shot.complete);
        for entry in &shot.frames {
            assert_eq!(entry.timestamp_ns, timestamp_of(entry.camera, i as u64));
        }
    }
    assert_frames_bit_exact(&session);
    // The report serialises and summarises.
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(json["shots_persisted"], 150);
    assert_eq!(json["status"]["state"], "complete");
    assert!(
        report
            .to_string()
            .contains("150 persisted (150 complete, 0 incomplete)")
    );
}

#[test]
fn a_camera_that_errors_is_recorded_and_missing_from_later_shots() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s2");
    let k = 20;
    let mut source = MockSource::six(Some(60), Some(Duration::from_millis(5)));
    source.cameras[2].fail_at = Some(k);
    let opts = PipelineOptions {
        process: false,
        backpressure: Backpressure::Block,
        ..options()
    };
    let report = run_capture(
        Box::new(source),
        &rig(),
        &dir,
        &opts,
        &mut ConcatMerge,
        &mut NullSink,
    )
    .unwrap();
    // The others ended normally: the capture completed without camera 2.
    assert_eq!(report.status, SessionStatus::Complete, "{report}");
    let cam2 = report.camera(2).unwrap();
    assert_eq!((cam2.received, cam2.persisted), (k, k));
    assert!(
        matches!(&cam2.end, scanbooth::pipeline::CameraEnd::Disconnected { reason } if reason.contains("USB cable pulled")),
        "{:?}",
        cam2.end
    );
    assert_eq!(report.camera(0).unwrap().persisted, 60);

    let session = Session::open(&dir).unwrap();
    let m = session.manifest();
    assert_eq!(m.camera_events.len(), 1, "{:?}", m.camera_events);
    let event = &m.camera_events[0];
    assert_eq!(event.camera, 2);
    assert_eq!(event.kind, CameraEventKind::Disconnected);
    // Recorded right after the shot holding the camera's last frame.
    assert_eq!(event.at_shot, k as usize);
    assert_eq!(event.at_ns, timestamp_of(2, k - 1));
    assert_eq!(m.shots.len(), 60);
    for shot in &m.shots {
        if shot.index < k as usize {
            assert!(shot.complete, "shot {}", shot.index);
        } else {
            assert_eq!(shot.missing, vec![2], "shot {}", shot.index);
            assert!(!shot.complete);
        }
    }
    assert_eq!(report.shots_incomplete, 40);
    assert_frames_bit_exact(&session);
}

#[test]
fn slow_storage_drops_are_counted_recorded_and_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s3");
    let rig = rig();
    // Seven writes of 10 ms per shot against a frame every 2 ms.
    let storage = FaultyStorage::slow(Duration::from_millis(10));
    let writer = SessionWriter::create_with_storage(&dir, &rig, "s3", Box::new(storage)).unwrap();
    let opts = PipelineOptions {
        process: false,
        backpressure: Backpressure::DropAfter(Duration::from_millis(5)),
        capacities: Capacities {
            frames_per_camera: 1,
            shots: 1,
            ..Capacities::default()
        },
        ..options()
    };
    let report = run_capture_into(
        Box::new(MockSource::six(Some(40), Some(Duration::from_millis(2)))),
        writer,
        &shot_assembler(opts.assembly),
        &opts,
        &mut ConcatMerge,
        &mut NullSink,
    )
    .unwrap();
    // The capture continues through drops and completes.
    assert_eq!(report.status, SessionStatus::Complete, "{report}");
    assert!(report.frames_dropped() > 0, "{report}");
    assert!(!report.persistence_kept_up);
    assert!(
        report.to_string().contains("persistence could not keep up"),
        "{report}"
    );
    for c in &report.cameras {
        assert_eq!(c.received, 40);
        assert_eq!(c.lost, 0, "{c:?}");
        assert_eq!(c.received, c.persisted + c.dropped, "{c:?}");
    }
    let session = Session::open(&dir).unwrap();
    let events = &session.manifest().camera_events;
    for c in report.cameras.iter().filter(|c| c.dropped > 0) {
        assert!(
            events
                .iter()
                .any(|e| e.camera == c.camera && e.kind == CameraEventKind::DroppedFrames),
            "camera {} dropped {} frames but has no dropped_frames event: {events:?}",
            c.camera,
            c.dropped
        );
    }
    assert!(
        events
            .iter()
            .all(|e| e.kind == CameraEventKind::DroppedFrames)
    );
    assert_eq!(report.camera_events, *events);
    assert_frames_bit_exact(&session);
}

#[test]
fn slow_storage_with_blocking_sources_loses_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s3b");
    let rig = rig();
    let storage = FaultyStorage::slow(Duration::from_millis(5));
    let writer = SessionWriter::create_with_storage(&dir, &rig, "s3b", Box::new(storage)).unwrap();
    let opts = PipelineOptions {
        process: false,
        backpressure: Backpressure::Block,
        capacities: Capacities {
            frames_per_camera: 1,
            shots: 1,
            ..Capacities::default()
        },
        ..options()
    };
    let report = run_capture_into(
        Box::new(MockSource::six(Some(8), None)),
        writer,
        &shot_assembler(opts.assembly),
        &opts,
        &mut ConcatMerge,
        &mut NullSink,
    )
    .unwrap();
    assert_eq!(report.status, SessionStatus::Complete, "{report}");
    assert!(report.persistence_kept_up);
    assert_eq!(report.shots_complete, 8);
    for c in &report.cameras {
        assert_eq!((c.received, c.persisted, c.dropped), (8, 8, 0));
    }
    // The frame channel was full (five or six left after a take): the
    // sources waited for the disk instead of dropping.
    let frames_queue = &report.queues[0];
    assert_eq!(
        (frames_queue.name.as_str(), frames_queue.capacity),
        ("frames", 6)
    );
    assert!(
        (5..=6).contains(&frames_queue.max_depth),
        "{frames_queue:?}"
    );
    assert_frames_bit_exact(&Session::open(&dir).unwrap());
}

#[test]
fn a_failing_write_fails_the_session_and_keeps_acknowledged_shots() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s4");
    let rig = rig();
    // Write 0 is the first manifest; shot s writes its six frames (1 + 7s …
    // 6 + 7s) then its manifest (7 + 7s): write 73 is a frame of shot 10.
    let storage = FaultyStorage::fail_nth_write(1 + 7 * 10 + 2, io::ErrorKind::StorageFull);
    let writer = SessionWriter::create_with_storage(&dir, &rig, "s4", Box::new(storage)).unwrap();
    let opts = PipelineOptions {
        process: false,
        backpressure: Backpressure::Block,
        // One shot per manifest write, so the write count above is exact.
        group_commit: 1,
        ..options()
    };
    let report = within(Duration::from_secs(60), move || {
        run_capture_into(
            Box::new(MockSource::six(None, Some(Duration::from_millis(1)))),
            writer,
            &shot_assembler(opts.assembly),
            &opts,
            &mut ConcatMerge,
            &mut NullSink,
        )
        .unwrap()
    });
    let SessionStatus::Failed { reason } = &report.status else {
        panic!("expected failed, got {report}");
    };
    assert!(reason.contains("shot 10"), "{reason}");
    assert!(reason.contains("injected failure of write #73"), "{reason}");
    assert!(report.status_written);
    assert_eq!(report.shots_persisted, 10);
    assert_accounted(&report);
    let session = Session::open(&dir).unwrap();
    assert_eq!(session.manifest().status, report.status);
    assert_eq!(session.shot_count(), 10);
    assert_frames_bit_exact(&session);
}

/// A sink that presses "Ctrl-C" once it has shot `at`.
struct StopAt {
    at: usize,
    stop: StopHandle,
    seen: Vec<usize>,
}

impl ShotSink for StopAt {
    fn accept(&mut self, shot_index: usize, _shot: MergedShot) -> Result<(), StageError> {
        self.seen.push(shot_index);
        if shot_index == self.at {
            self.stop.request("operator pressed Ctrl-C");
        }
        Ok(())
    }
}

#[test]
fn stop_handle_interrupts_and_drains_what_was_captured() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s5");
    let stop = StopHandle::new();
    let opts = PipelineOptions {
        backpressure: Backpressure::Block,
        stop: stop.clone(),
        ..options()
    };
    let rig = rig();
    let (report, seen) = within(Duration::from_secs(60), move || {
        let mut sink = StopAt {
            at: 5,
            stop,
            seen: Vec::new(),
        };
        let report = run_capture(
            Box::new(MockSource::six(None, Some(Duration::from_millis(2)))),
            &rig,
            &dir,
            &opts,
            &mut ConcatMerge,
            &mut sink,
        )
        .unwrap();
        (report, sink.seen)
    });
    assert_eq!(
        report.status,
        SessionStatus::Interrupted {
            reason: "operator pressed Ctrl-C".to_string()
        }
    );
    assert!(report.shots_persisted >= 6, "{report}");
    // Everything captured before the stop went through every stage.
    assert_eq!(report.shots_merged, report.shots_persisted, "{report}");
    assert_eq!(seen, (0..report.shots_persisted).collect::<Vec<_>>());
    for c in &report.cameras {
        assert_eq!(c.end, scanbooth::pipeline::CameraEnd::Stopped);
        assert_eq!(c.lost, 0, "{c:?}");
    }
    let session = Session::open(&tmp.path().join("s5")).unwrap();
    assert_eq!(session.manifest().status, report.status);
    assert_eq!(session.shot_count(), report.shots_persisted);
    assert_frames_bit_exact(&session);
}

/// A merge that fails (or panics) at shot `at`.
struct BadMerge {
    at: usize,
    seen: usize,
    panic: bool,
}

impl MergeStage for BadMerge {
    fn merge(&mut self, rig: &Rig, views: Vec<ProcessedView>) -> Result<MergedShot, StageError> {
        let n = self.seen;
        self.seen += 1;
        if n == self.at {
            if self.panic {
                panic!("boom in ICP");
            }
            return Err("ICP diverged".into());
        }
        ConcatMerge.merge(rig, views)
    }
}

fn run_with_bad_merge(panic: bool, name: &str) -> (PipelineReport, tempfile::TempDir) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join(name);
    let opts = PipelineOptions {
        backpressure: Backpressure::Block,
        ..options()
    };
    let rig = rig();
    let report = within(Duration::from_secs(60), move || {
        run_capture(
            Box::new(MockSource::six(None, Some(Duration::from_millis(2)))),
            &rig,
            &dir,
            &opts,
            &mut BadMerge {
                at: 3,
                seen: 0,
                panic,
            },
            &mut NullSink,
        )
        .unwrap()
    });
    (report, tmp)
}

fn assert_failed_session(report: &PipelineReport, dir: &std::path::Path, needle: &str) {
    let SessionStatus::Failed { reason } = &report.status else {
        panic!("expected failed, got {report}");
    };
    assert!(reason.contains(needle), "{reason}");
    // Merge saw shots 0..=3; shots captured meanwhile are still persisted.
    assert!(report.shots_persisted >= 4, "{report}");
    assert_eq!(report.shots_merged, 3, "{report}");
    assert_accounted(report);
    let session = Session::open(dir).unwrap();
    assert_eq!(session.manifest().status, report.status);
    assert_eq!(session.shot_count(), report.shots_persisted);
    assert_frames_bit_exact(&session);
}

#[test]
fn a_merge_error_fails_the_capture_without_hanging() {
    let (report, tmp) = run_with_bad_merge(false, "s6");
    assert_failed_session(
        &report,
        &tmp.path().join("s6"),
        "merge: shot 3: ICP diverged",
    );
}

#[test]
fn a_merge_panic_fails_the_capture_without_hanging() {
    let (report, tmp) = run_with_bad_merge(true, "s7");
    assert_failed_session(
        &report,
        &tmp.path().join("s7"),
        "merge stage panicked: boom in ICP",
    );
}

#[test]
fn shot_limit_completes_with_exactly_that_many_shots() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s8");
    let opts = PipelineOptions {
        process: false,
        backpressure: Backpressure::Block,
        max_shots: Some(12),
        ..options()
    };
    let rig = rig();
    let report = within(Duration::from_secs(60), move || {
        run_capture(
            Box::new(MockSource::six(None, Some(Duration::from_millis(2)))),
            &rig,
            &dir,
            &opts,
            &mut ConcatMerge,
            &mut NullSink,
        )
        .unwrap()
    });
    assert_eq!(report.status, SessionStatus::Complete, "{report}");
    assert_eq!(report.shots_persisted, 12);
    assert_accounted(&report);
    for c in &report.cameras {
        assert_eq!(c.persisted, 12);
        assert_eq!(c.lost, 0, "{c:?}");
    }
    assert_eq!(
        Session::open(&tmp.path().join("s8")).unwrap().shot_count(),
        12
    );
}

#[test]
fn a_stream_of_an_unknown_camera_is_refused_and_the_session_says_why() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s9");
    let mut source = MockSource::six(Some(3), None);
    source.cameras[5].camera = 9;
    let err = run_capture(
        Box::new(source),
        &rig(),
        &dir,
        &options(),
        &mut ConcatMerge,
        &mut NullSink,
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("camera 9: not in the rig"), "{msg}");
    assert_eq!(
        scanbooth::error::Classify::class(&err),
        scanbooth::ErrorClass::BadInput
    );
    let session = Session::open(&dir).unwrap();
    assert!(
        matches!(&session.manifest().status, SessionStatus::Failed { reason } if reason.contains("camera 9")),
        "{:?}",
        session.manifest().status
    );
}

#[test]
fn bad_options_name_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let opts = PipelineOptions {
        capacities: Capacities {
            shots: 0,
            ..Capacities::default()
        },
        ..options()
    };
    let err = run_capture(
        Box::new(MockSource::six(Some(1), None)),
        &rig(),
        &tmp.path().join("s10"),
        &opts,
        &mut ConcatMerge,
        &mut NullSink,
    )
    .unwrap_err();
    assert_eq!(
        err.to_string(),
        "pipeline option capacities.shots = 0: expected at least 1 item"
    );
}

#[test]
fn duration_limit_completes_and_loses_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s11");
    let opts = PipelineOptions {
        process: false,
        backpressure: Backpressure::Block,
        duration: Some(Duration::from_millis(310)),
        ..options()
    };
    let rig = rig();
    let report = within(Duration::from_secs(60), move || {
        run_capture(
            Box::new(MockSource::six(None, Some(Duration::from_millis(10)))),
            &rig,
            &dir,
            &opts,
            &mut ConcatMerge,
            &mut NullSink,
        )
        .unwrap()
    });
    assert_eq!(report.status, SessionStatus::Complete, "{report}");
    // 310 ms of capture time by the shots' timestamps (33.3 ms apart, each
    // stamped by its first-arrived camera, 0-0.5 ms after the slot;
    // delivered every 10 ms): the shots at 0, 33.3, …, 300 ms, i.e. exactly
    // 10, however fast or slow the machine.
    assert_eq!(report.shots_persisted, 10, "{report}");
    for c in &report.cameras {
        assert_eq!(c.end, scanbooth::pipeline::CameraEnd::Stopped);
        assert_eq!((c.lost, c.dropped), (0, 0), "{c:?}");
        assert_eq!(c.persisted, 10, "{c:?}");
        assert_eq!(c.received, c.persisted + c.after_limit, "{c:?}");
    }
    let session = Session::open(&tmp.path().join("s11")).unwrap();
    assert_eq!(session.shot_count(), report.shots_persisted);
    assert_frames_bit_exact(&session);
}

#[test]
fn a_panicking_camera_stream_fails_the_capture_without_hanging() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s12");
    let mut source = MockSource::six(None, Some(Duration::from_millis(2)));
    source.cameras[3].panic_at = Some(5);
    let opts = PipelineOptions {
        backpressure: Backpressure::Block,
        ..options()
    };
    let rig = rig();
    let report = within(Duration::from_secs(60), move || {
        run_capture(
            Box::new(source),
            &rig,
            &dir,
            &opts,
            &mut ConcatMerge,
            &mut NullSink,
        )
        .unwrap()
    });
    assert_eq!(
        report.status,
        SessionStatus::Failed {
            reason: "camera 3 stage panicked: driver bug in camera 3".to_string()
        }
    );
    assert!(matches!(
        &report.camera(3).unwrap().end,
        scanbooth::pipeline::CameraEnd::Panicked { reason } if reason == "driver bug in camera 3"
    ));
    assert_eq!(report.camera(3).unwrap().persisted, 5);
    assert_accounted(&report);
    let session = Session::open(&tmp.path().join("s12")).unwrap();
    assert_eq!(session.manifest().status, report.status);
    assert_frames_bit_exact(&session);
}
