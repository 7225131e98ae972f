//! 200 randomised captures through the threaded pipeline with injected
//! faults: camera disconnects, stalls, corrupt frames and
//! panicking drivers; a slow disk and a write that fails; a merge stage
//! that errors; an operator stop. For every run: it ends (bounded, no hang),
//! every frame acknowledged as persisted reads back bit-exact, every frame
//! received is accounted for, and the session's status says what happened.
//!
//! Seeded: run `r` of the stress draws everything from `SplitMix(r)`; a
//! failure prints the run's plan, and `FAULT_STRESS_RUN=r` reruns that one.

use std::io;
use std::time::Duration;

use scanbooth::depth::ProcessedView;
use scanbooth::io::atomic::{FaultyStorage, RealStorage, Storage};
use scanbooth::io::session::{Session, SessionStatus, SessionWriter};
use scanbooth::pipeline::{
    AssemblyOptions, Backpressure, ConcatMerge, MergeStage, MergedShot, NullSink, PipelineOptions,
    StageError, StopHandle, run_capture_into, shot_assembler,
};

mod common;
use common::SplitMix;
use common::mock::*;

/// The faults of one run.
#[derive(Debug, Clone)]
struct Plan {
    frames: u64,
    pace_ms: u64,
    disconnect: Vec<(u16, u64)>,
    panic: Option<(u16, u64)>,
    stall: Vec<(u16, u64, u64)>,
    corrupt: Vec<(u16, u64)>,
    slow_disk_ms: u64,
    fail_write: Option<usize>,
    merge_fails_at: Option<usize>,
    process: bool,
    block: bool,
    stop_after_ms: Option<u64>,
}

fn plan(run: u64) -> Plan {
    let mut r = SplitMix(run.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0xFA17);
    let mut chance = |percent: u64| r.next_u64() % 100 < percent;
    let (a, b, c, d, e, f, g, h, i) = (
        chance(25),
        chance(8),
        chance(25),
        chance(25),
        chance(25),
        chance(15),
        chance(15),
        chance(50),
        chance(10),
    );
    let frames = 6 + r.below(20) as u64;
    let mut pick = |n: u64| r.next_u64() % n;
    let mut p = Plan {
        frames,
        pace_ms: pick(3),
        disconnect: Vec::new(),
        panic: None,
        stall: Vec::new(),
        corrupt: Vec::new(),
        slow_disk_ms: 0,
        fail_write: None,
        merge_fails_at: None,
        process: h,
        block: pick(2) == 0,
        stop_after_ms: None,
    };
    if a {
        for _ in 0..=pick(2) {
            p.disconnect.push((pick(6) as u16, pick(frames)));
        }
    }
    if b {
        p.panic = Some((pick(6) as u16, pick(frames)));
    }
    if c {
        p.stall.push((pick(6) as u16, pick(frames), 20 + pick(150)));
    }
    if d {
        for _ in 0..=pick(2) {
            p.corrupt.push((pick(6) as u16, pick(frames)));
        }
        // One corrupt frame per camera at most (the mock's knob).
        p.corrupt.sort_unstable();
        p.corrupt.dedup_by_key(|x| x.0);
    }
    if e {
        p.slow_disk_ms = 1 + pick(3);
    }
    if f {
        // Write 0 is the first manifest, then up to 7 writes per shot.
        p.fail_write = Some(pick(frames * 7 + 1) as usize);
    }
    if g && p.process {
        p.merge_fails_at = Some(pick(frames) as usize);
    }
    if i {
        p.stop_after_ms = Some(pick(40));
    }
    p
}

/// A merge stage that fails at shot `at` (concatenates otherwise).
struct FailingMerge {
    at: Option<usize>,
    seen: usize,
}

impl MergeStage for FailingMerge {
    fn merge(
        &mut self,
        rig: &scanbooth::calib::Rig,
        views: Vec<ProcessedView>,
    ) -> Result<MergedShot, StageError> {
        let k = self.seen;
        self.seen += 1;
        if self.at == Some(k) {
            return Err(format!("injected merge failure at shot {k}").into());
        }
        ConcatMerge.merge(rig, views)
    }
}

fn run_one(run: u64) {
    let p = plan(run);
    let tmp = match std::fs::metadata("/dev/shm") {
        // The stress tests the pipeline's logic, not the disk: a RAM
        // folder keeps 200 runs of fsyncs fast where one exists.
        Ok(m) if m.is_dir() => tempfile::tempdir_in("/dev/shm").unwrap(),
        _ => tempfile::tempdir().unwrap(),
    };
    let dir = tmp.path().join(format!("run{run}"));
    let mut source = MockSource::six(
        Some(p.frames),
        (p.pace_ms > 0).then(|| Duration::from_millis(p.pace_ms)),
    );
    for &(c, k) in &p.disconnect {
        source.cameras[c as usize].fail_at = Some(k);
    }
    if let Some((c, k)) = p.panic {
        source.cameras[c as usize].panic_at = Some(k);
    }
    for &(c, k, ms) in &p.stall {
        source.cameras[c as usize].stall_at = Some((k, Duration::from_millis(ms)));
    }
    for &(c, k) in &p.corrupt {
        source.cameras[c as usize].corrupt_at = Some(k);
    }
    let storage: Box<dyn Storage> = match (p.fail_write, p.slow_disk_ms) {
        (Some(n), _) => Box::new(FaultyStorage::fail_nth_write(n, io::ErrorKind::StorageFull)),
        (None, 0) => Box::new(RealStorage),
        (None, ms) => Box::new(FaultyStorage::slow(Duration::from_millis(ms))),
    };
    let stop = StopHandle::new();
    let opts = PipelineOptions {
        process: p.process,
        backpressure: if p.block {
            Backpressure::Block
        } else {
            Backpressure::DropAfter(Duration::from_millis(5))
        },
        assembly: AssemblyOptions {
            timeout: Duration::from_millis(60),
            ..AssemblyOptions::default()
        },
        stop: stop.clone(),
        group_commit: 1,
        ..PipelineOptions::default()
    };
    if let Some(ms) = p.stop_after_ms {
        let stop = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(ms));
            stop.request("operator stop (injected)");
        });
    }
    let rig = rig();
    let plan_text = format!("run {run}: {p:?}");
    let dir2 = dir.clone();
    let merge_fails_at = p.merge_fails_at;
    let report = within(Duration::from_secs(60), move || {
        let writer = SessionWriter::create_with_storage(&dir2, &rig, "stress", storage)
            .expect("the first manifest (write 0) is never the injected failure here");
        run_capture_into(
            Box::new(source),
            writer,
            &shot_assembler(opts.assembly),
            &opts,
            &mut FailingMerge {
                at: merge_fails_at,
                seen: 0,
            },
            &mut NullSink,
        )
        .unwrap()
    });
    assert_accounted(&report);
    let session =
        Session::open(&dir).unwrap_or_else(|e| panic!("{plan_text}: session does not open: {e}"));
    assert!(session.verified(), "{plan_text}");
    assert_eq!(
        session.shot_count(),
        report.shots_persisted,
        "{plan_text}: {report}"
    );
    assert_frames_bit_exact(&session);
    // The status says what happened.
    let manifest = &session.manifest().status;
    if report.status_written {
        assert_eq!(manifest, &report.status, "{plan_text}");
    } else {
        // Only an injected write failure may keep the final status from
        // being written; the session then stays `recording` (a crash).
        assert!(p.fail_write.is_some(), "{plan_text}: {report}");
        assert_eq!(manifest, &SessionStatus::Recording, "{plan_text}");
    }
    let reason = match &report.status {
        SessionStatus::Failed { reason } => Some(reason.clone()),
        _ => None,
    };
    if let Some(reason) = &reason {
        let explained = (p.fail_write.is_some() && reason.contains("injected failure of write"))
            || (p.panic.is_some() && reason.contains("driver bug"))
            || (p.merge_fails_at.is_some() && reason.contains("injected merge failure"))
            || (!p.disconnect.is_empty() && reason.contains("disconnected"));
        assert!(explained, "{plan_text}: unexplained failure: {reason}");
    }
    if p.fail_write.is_none()
        && p.panic.is_none()
        && p.merge_fails_at.is_none()
        && p.disconnect.is_empty()
    {
        // Nothing fatal was injected: the run completes or is interrupted
        // by the operator, never fails.
        assert!(reason.is_none(), "{plan_text}: {report}");
        if p.stop_after_ms.is_none() {
            assert_eq!(report.status, SessionStatus::Complete, "{plan_text}");
        }
        if p.block && p.stop_after_ms.is_none() && p.stall.is_empty() {
            // Blocking sources, no stall (a stall beyond the assembly
            // timeout rightly leaves shots incomplete and the stalled
            // camera's late frames discarded), nothing lost: every good
            // frame persisted, every corrupt one rejected.
            for c in &report.cameras {
                let corrupt = p.corrupt.iter().filter(|x| x.0 == c.camera).count() as u64;
                assert_eq!(c.rejected, corrupt, "{plan_text}: {c:?}");
                assert_eq!(c.persisted, p.frames, "{plan_text}: {c:?}");
            }
        }
    }
}

fn runs(range: std::ops::Range<u64>) {
    if let Ok(one) = std::env::var("FAULT_STRESS_RUN") {
        let r: u64 = one.parse().expect("FAULT_STRESS_RUN=<run number>");
        if range.contains(&r) {
            run_one(r);
        }
        return;
    }
    for r in range {
        run_one(r);
    }
}

// Four tests of 50 runs, so the harness spreads them over the cores.
#[test]
fn stress_runs_0_to_49() {
    runs(0..50);
}

#[test]
fn stress_runs_50_to_99() {
    runs(50..100);
}

#[test]
fn stress_runs_100_to_149() {
    runs(100..150);
}

#[test]
fn stress_runs_150_to_199() {
    runs(150..200);
}

#[test]
fn the_plans_inject_every_kind_of_fault() {
    // The 200 plans between them exercise every fault (so the stress
    // cannot silently become a plain capture test).
    let plans: Vec<Plan> = (0..200).map(plan).collect();
    let count = |f: &dyn Fn(&Plan) -> bool| plans.iter().filter(|p| f(p)).count();
    assert!(count(&|p| !p.disconnect.is_empty()) >= 30);
    assert!(count(&|p| p.panic.is_some()) >= 8);
    assert!(count(&|p| !p.stall.is_empty()) >= 30);
    assert!(count(&|p| !p.corrupt.is_empty()) >= 30);
    assert!(count(&|p| p.slow_disk_ms > 0) >= 30);
    assert!(count(&|p| p.fail_write.is_some()) >= 15);
    assert!(count(&|p| p.merge_fails_at.is_some()) >= 8);
    assert!(count(&|p| p.stop_after_ms.is_some()) >= 8);
}
