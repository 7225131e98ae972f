//! [`run_capture`]: builds the channels, runs every stage in a thread scope,
//! joins them, finishes the session and assembles the report.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::thread;
use std::time::Instant;

use crossbeam_channel::bounded;

use super::assemble::Assemble;
use super::merge::{MergeStage, ShotSink};
use super::report::{CameraEnd, CameraReport, PipelineReport, QueueGauge, StageTimer};
use super::stages::{
    CameraOutcome, Control, PersistOutcome, assembly_stage, camera_stage, guarded, merge_stage,
    persist_stage, process_stage, sink_stage,
};
use super::{PipelineError, PipelineOptions};
use crate::acquire::{AssemblyOptions, ShotAssembler};
use crate::acquire::{CameraStream, FrameSource};
use crate::calib::Rig;
use crate::io::session::{SessionStatus, SessionWriter};

/// The default assembler factory: a [`ShotAssembler`] over the
/// streams' cameras.
pub fn shot_assembler(options: AssemblyOptions) -> impl Fn(&[u16]) -> Box<dyn Assemble> {
    move |cameras| Box::new(ShotAssembler::new(cameras, options))
}

/// Captures from `source` into a new session folder `session_dir` (created
/// owner-only; it must not exist or be empty; the session id is the folder's
/// name) calibrated by `rig`, with the default assembler
/// ([`ShotAssembler`] with `options.assembly`). Each persisted
/// shot is processed, merged by `merge` and handed to `sink` unless
/// `options.process` is false. See [`run_capture_into`].
pub fn run_capture(
    source: Box<dyn FrameSource>,
    rig: &Rig,
    session_dir: &Path,
    options: &PipelineOptions,
    merge: &mut dyn MergeStage,
    sink: &mut dyn ShotSink,
) -> Result<PipelineReport, PipelineError> {
    let id = session_dir.file_name().map_or_else(
        || "session".to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let writer = SessionWriter::create(session_dir, rig, &id)?;
    let assembler = shot_assembler(options.assembly);
    run_capture_into(source, writer, &assembler, options, merge, sink)
}

fn check_options(options: &PipelineOptions) -> Result<(), PipelineError> {
    let c = &options.capacities;
    for (field, value) in [
        ("capacities.frames_per_camera", c.frames_per_camera),
        ("capacities.shots", c.shots),
        ("capacities.persisted", c.persisted),
        ("capacities.views", c.views),
        ("capacities.merged", c.merged),
        ("group_commit", options.group_commit),
    ] {
        if value == 0 {
            return Err(PipelineError::BadOption {
                field,
                value: "0".to_string(),
                expected: "at least 1 item",
            });
        }
    }
    if options.poll_wait.is_zero() {
        return Err(PipelineError::BadOption {
            field: "poll_wait",
            value: "0 s".to_string(),
            expected: "a positive duration",
        });
    }
    if options.max_shots == Some(0) {
        return Err(PipelineError::BadOption {
            field: "max_shots",
            value: "0".to_string(),
            expected: "at least 1 shot, or none for no limit",
        });
    }
    Ok(())
}

/// Why the streams cannot be run against the rig, if they cannot.
fn check_streams(
    source_name: &str,
    streams: &[Box<dyn CameraStream>],
    rig: &Rig,
) -> Result<(), PipelineError> {
    if streams.is_empty() {
        return Err(PipelineError::NoStreams {
            source_name: source_name.to_string(),
        });
    }
    let mut seen = BTreeSet::new();
    for stream in streams {
        let camera = stream.camera();
        let problem = if rig.camera(camera).is_none() {
            Some("not in the rig")
        } else if !seen.insert(camera) {
            Some("has two streams")
        } else {
            None
        };
        if let Some(problem) = problem {
            return Err(PipelineError::BadStream {
                source_name: source_name.to_string(),
                camera,
                problem,
                rig_cameras: rig.camera_ids(),
            });
        }
    }
    Ok(())
}

/// As [`run_capture`] into an already created session `writer` (its rig is
/// the calibration; a writer over a test storage injects faults), with the
/// shot assembler `make_assembler(stream camera ids)`.
///
/// If the source cannot open or its streams do not fit the rig, the
/// session is finished `failed` with that reason and the error returned.
/// Otherwise the capture runs until every stream has ended, `options.stop`
/// is requested, `options.duration` or `options.max_shots` is reached, or
/// a stage fails; then every stage drains and ends, the session is finished
/// with the status in the report, and the report is returned.
pub fn run_capture_into(
    source: Box<dyn FrameSource>,
    mut writer: SessionWriter,
    make_assembler: &dyn Fn(&[u16]) -> Box<dyn Assemble>,
    options: &PipelineOptions,
    merge: &mut dyn MergeStage,
    sink: &mut dyn ShotSink,
) -> Result<PipelineReport, PipelineError> {
    let start = Instant::now();
    let source_name = source.describe();
    let fail_session = |writer: SessionWriter, e: PipelineError| {
        // Best effort: the session should say why it holds nothing.
        let _ = writer.finish(SessionStatus::Failed {
            reason: e.to_string(),
        });
        Err(e)
    };
    if let Err(e) = check_options(options) {
        return fail_session(writer, e);
    }
    let rig = writer.manifest().rig.clone();
    let streams = match source.into_streams() {
        Ok(s) => s,
        Err(e) => return fail_session(writer, e.into()),
    };
    if let Err(e) = check_streams(&source_name, &streams, &rig) {
        return fail_session(writer, e);
    }
    let cameras: Vec<u16> = streams.iter().map(|s| s.camera()).collect();
    let mut assembler = make_assembler(&cameras);
    let ctl = Control::new(options.stop.clone(), start, options.duration);
    let caps = options.capacities;

    let frames_cap = caps.frames_per_camera.saturating_mul(cameras.len());
    let (frame_tx, frame_rx) = bounded(frames_cap);
    let (shot_tx, shot_rx) = bounded(caps.shots);
    let (persisted_tx, persisted_rx) = bounded(caps.persisted);
    let (views_tx, views_rx) = bounded(caps.views);
    let (merged_tx, merged_rx) = bounded(caps.merged);
    let gauges = [
        QueueGauge::new("frames", frames_cap),
        QueueGauge::new("shots", caps.shots),
        QueueGauge::new("persisted", caps.persisted),
        QueueGauge::new("views", caps.views),
        QueueGauge::new("merged", caps.merged),
    ];
    let [g_frames, g_shots, g_persisted, g_views, g_merged] = &gauges;

    let mut persist_out = PersistOutcome::default();
    let mut assembly_timer = StageTimer::default();
    let mut process_timer = StageTimer::default();
    let mut merge_timer = StageTimer::default();
    let mut sink_timer = StageTimer::default();
    let ctl = &ctl;
    let rig_ref = &rig;

    let camera_outcomes: Vec<CameraOutcome> = thread::scope(|s| {
        let mut handles = Vec::new();
        for stream in streams {
            let id = stream.camera();
            let tx = frame_tx.clone();
            handles.push(s.spawn(move || {
                let mut out = CameraOutcome::new(id);
                if let Some(camera) = rig_ref.camera(id) {
                    let name = format!("camera {id}");
                    if let Some(msg) = guarded(ctl, &name, || {
                        camera_stage(stream, camera, tx, options, ctl, &mut out)
                    }) {
                        out.end = CameraEnd::Panicked { reason: msg };
                    }
                }
                out
            }));
        }
        drop(frame_tx);

        let assembler = &mut *assembler;
        let assembly_timer = &mut assembly_timer;
        let tick = options.poll_wait;
        s.spawn(move || {
            guarded(ctl, "assembly", || {
                assembly_stage(frame_rx, shot_tx, assembler, tick, g_frames, assembly_timer)
            })
        });

        let writer = &mut writer;
        let persist_out = &mut persist_out;
        let to_process = options.process.then_some(persisted_tx);
        s.spawn(move || {
            guarded(ctl, "persist", || {
                persist_stage(
                    shot_rx,
                    to_process,
                    writer,
                    options,
                    ctl,
                    g_shots,
                    persist_out,
                )
            })
        });

        if options.process {
            let process_timer = &mut process_timer;
            s.spawn(move || {
                guarded(ctl, "process", || {
                    process_stage(
                        persisted_rx,
                        views_tx,
                        rig_ref,
                        options,
                        ctl,
                        g_persisted,
                        process_timer,
                    )
                })
            });
            let merge_timer = &mut merge_timer;
            s.spawn(move || {
                guarded(ctl, "merge", || {
                    merge_stage(
                        views_rx,
                        merged_tx,
                        rig_ref,
                        merge,
                        ctl,
                        g_views,
                        merge_timer,
                    )
                })
            });
            let sink_timer = &mut sink_timer;
            s.spawn(move || {
                guarded(ctl, "sink", || {
                    sink_stage(merged_rx, sink, ctl, g_merged, sink_timer)
                })
            });
        }

        // Every stage body catches its own panic, so a join error cannot
        // happen; the camera outcome is kept either way.
        handles
            .into_iter()
            .zip(&cameras)
            .map(|(h, &id)| {
                h.join().unwrap_or_else(|_| {
                    let mut out = CameraOutcome::new(id);
                    out.end = CameraEnd::Panicked {
                        reason: "camera thread panicked".to_string(),
                    };
                    out
                })
            })
            .collect()
    });

    let every_camera_lost = camera_outcomes
        .iter()
        .all(|c| matches!(c.end, CameraEnd::Disconnected { .. }));
    let mut status = if let Some(reason) = ctl.failure() {
        SessionStatus::Failed { reason }
    } else if let Some(reason) = options.stop.reason() {
        SessionStatus::Interrupted { reason }
    } else if every_camera_lost {
        SessionStatus::Failed {
            reason: "every camera disconnected".to_string(),
        }
    } else {
        SessionStatus::Complete
    };
    let manifest = writer.manifest().clone();
    let session_dir = writer.dir().to_path_buf();
    let status_written = match writer.finish(status.clone()) {
        Ok(_) => true,
        Err(e) => {
            let why = format!("writing the final session.json: {e}");
            status = match status {
                SessionStatus::Failed { reason } => SessionStatus::Failed {
                    reason: format!("{reason}; {why}"),
                },
                _ => SessionStatus::Failed { reason: why },
            };
            false
        }
    };

    let mut persisted: BTreeMap<u16, u64> = BTreeMap::new();
    for shot in &manifest.shots {
        for f in &shot.frames {
            *persisted.entry(f.camera).or_default() += 1;
        }
    }
    let shots_complete = manifest.shots.iter().filter(|s| s.complete).count();
    let mut stages = Vec::new();
    let mut cameras_report = Vec::new();
    let discarded_by_assembly = assembler.discarded();
    for c in camera_outcomes {
        let persisted = persisted.get(&c.camera).copied().unwrap_or(0);
        let after_limit = persist_out.after_limit.get(&c.camera).copied().unwrap_or(0);
        let discarded = discarded_by_assembly.get(&c.camera).copied().unwrap_or(0);
        let lost = c
            .received
            .saturating_sub(c.rejected + c.dropped + discarded + persisted + after_limit);
        cameras_report.push(CameraReport {
            camera: c.camera,
            received: c.received,
            rejected: c.rejected,
            dropped: c.dropped,
            discarded,
            persisted,
            after_limit,
            lost,
            end: c.end,
        });
        stages.push(c.timer.report(format!("camera {}", c.camera)));
    }
    cameras_report.sort_by_key(|c| c.camera);
    stages.push(assembly_timer.report("assembly".to_string()));
    stages.push(persist_out.timer.report("persist".to_string()));
    let mut queues = vec![g_frames.report(), g_shots.report()];
    let (mut shots_processed, mut shots_merged) = (0, 0);
    if options.process {
        let process = process_timer.report("process".to_string());
        let merge = merge_timer.report("merge".to_string());
        shots_processed = process.items as usize;
        shots_merged = merge.items as usize;
        stages.extend([process, merge, sink_timer.report("sink".to_string())]);
        queues.extend([g_persisted.report(), g_views.report(), g_merged.report()]);
    }
    let dropped: u64 = cameras_report.iter().map(|c| c.dropped).sum();
    Ok(PipelineReport {
        source: source_name,
        session_dir,
        status,
        status_written,
        wall_time_ms: start.elapsed().as_secs_f64() * 1e3,
        processing_enabled: options.process,
        shots_persisted: manifest.shots.len(),
        shots_complete,
        shots_incomplete: manifest.shots.len() - shots_complete,
        shots_not_processed: persist_out.not_processed,
        shots_processed,
        shots_merged,
        persistence_kept_up: dropped == 0,
        backstop_hit: ctl.backstop_hit(),
        cameras: cameras_report,
        camera_events: manifest.camera_events.clone(),
        stages,
        queues,
    })
}
