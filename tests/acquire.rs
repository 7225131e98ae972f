//! Frame sources end to end: session replay (bit-exact, recorded pacing, a
//! corrupt frame), PLY folders, and the simulated rig (real-time delivery,
//! jitter, every fault kind), with shot assembly on top.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::Vec3;
use scanbooth::acquire::{
    AcquireError, AssemblyOptions, CameraStream, Clock, Corruption, DropFrames, Fault, Frame,
    FrameSource, ManualClock, Pacing, Poll, ReplaySource, ShotAssembler, SimOptions, SimulatedRig,
    read_ply_views,
};
use scanbooth::calib::{Rig, booth::booth6};
use scanbooth::geom::{PointCloud, TriMesh};
use scanbooth::io::depth_png::DepthImage;
use scanbooth::io::ply::{PlyEncoding, write_cloud_ply};
use scanbooth::io::session::Session;
use scanbooth::synth::raster::meshes::icosphere;
use scanbooth::synth::raster::render_depth;
use scanbooth::synth::scan::with_floor;
use scanbooth::synth::sensor::{SensorView, apply_sensor};

fn session_dir(name: &str) -> PathBuf {
    common::repo(&format!("fixtures/sessions/{name}"))
}

/// Polls `stream` until it ends; returns the frames and the error that
/// ended it, if any.
fn drain(stream: &mut dyn CameraStream, wait: Duration) -> (Vec<Frame>, Option<AcquireError>) {
    let mut frames = Vec::new();
    loop {
        match stream.poll(wait) {
            Ok(Poll::Frame(f)) => frames.push(f),
            Ok(Poll::Pending) => {}
            Ok(Poll::End) => return (frames, None),
            Err(e) => return (frames, Some(e)),
        }
    }
}

fn assert_replay_bit_exact(name: &str) {
    let dir = session_dir(name);
    let session = Session::open(&dir).unwrap();
    let manifest = session.manifest().clone();
    let source = Box::new(ReplaySource::open(&dir, Pacing::AsFastAsPossible).unwrap());
    assert!(source.describe().contains(name), "{}", source.describe());
    let mut streams = source.into_streams().unwrap();
    let ids: Vec<u16> = streams.iter().map(|s| s.camera()).collect();
    assert_eq!(
        ids, manifest.cameras,
        "{name}: one stream per camera, ascending"
    );
    let mut total = 0;
    for stream in &mut streams {
        let camera = stream.camera();
        let (frames, err) = drain(stream.as_mut(), Duration::from_millis(10));
        assert!(err.is_none(), "{name} camera {camera}: {err:?}");
        let expected: Vec<_> = manifest
            .shots
            .iter()
            .filter_map(|s| {
                s.frames
                    .iter()
                    .find(|f| f.camera == camera)
                    .map(|f| (s.index, f))
            })
            .collect();
        assert_eq!(frames.len(), expected.len(), "{name} camera {camera}");
        for (frame, (shot, entry)) in frames.iter().zip(&expected) {
            assert_eq!(frame.camera, camera);
            assert_eq!(frame.sequence, *shot as u64);
            assert_eq!(frame.timestamp_ns, entry.timestamp_ns);
            assert_eq!(
                frame.depth,
                session.frame(*shot, camera).unwrap(),
                "{name} shot {shot} camera {camera}"
            );
            assert_eq!(frame.color, session.color(*shot, camera).unwrap());
        }
        total += frames.len();
        assert!(
            matches!(stream.poll(Duration::ZERO), Ok(Poll::End)),
            "stays ended"
        );
    }
    let listed: usize = manifest.shots.iter().map(|s| s.frames.len()).sum();
    assert_eq!(total, listed, "{name}: every recorded frame replayed");
}

#[test]
fn replay_of_tiny_reproduces_every_frame_bit_exact() {
    assert_replay_bit_exact("tiny");
}

#[test]
fn replay_of_demo_reproduces_every_frame_bit_exact() {
    assert_replay_bit_exact("demo");
}

#[test]
fn recorded_pacing_takes_the_recorded_duration() {
    let dir = session_dir("tiny");
    let manifest = Session::open_unverified(&dir).unwrap().manifest().clone();
    let stamps: Vec<u64> = manifest
        .shots
        .iter()
        .flat_map(|s| s.frames.iter().map(|f| f.timestamp_ns))
        .collect();
    let recorded =
        Duration::from_nanos(stamps.iter().max().unwrap() - stamps.iter().min().unwrap());
    assert!(
        recorded > Duration::from_millis(30),
        "tiny spans {recorded:?}"
    );
    let source = Box::new(ReplaySource::open(&dir, Pacing::Recorded).unwrap());
    let mut streams = source.into_streams().unwrap();
    let started = Instant::now();
    // One thread round-robins the streams (they share one start instant).
    let mut ended = vec![false; streams.len()];
    let mut delivered = 0;
    while ended.iter().any(|e| !e) {
        for (stream, ended) in streams.iter_mut().zip(&mut ended) {
            if *ended {
                continue;
            }
            match stream.poll(Duration::from_millis(2)).unwrap() {
                Poll::Frame(_) => delivered += 1,
                Poll::Pending => {}
                Poll::End => *ended = true,
            }
        }
    }
    let elapsed = started.elapsed();
    assert_eq!(delivered, stamps.len());
    // Lower bound only: a loaded machine may take longer, never shorter.
    assert!(
        elapsed + Duration::from_millis(1) >= recorded,
        "replay took {elapsed:?}, recorded {recorded:?}"
    );
}

#[test]
fn recorded_pacing_on_a_manual_clock_delivers_each_frame_at_its_offset() {
    let dir = session_dir("tiny");
    let clock = Arc::new(ManualClock::new());
    let source = ReplaySource::open(&dir, Pacing::Recorded)
        .unwrap()
        .with_clock(clock.clone());
    let t0 = 1_000_000_000u64; // tiny's earliest timestamp
    let mut stream = source.stream(5).unwrap();
    // Camera 5 is triggered 0.5 ms after camera 0: first frame due at 0.5 ms.
    let wait = Duration::from_micros(200);
    let mut pendings = 0;
    let mut due = Vec::new();
    loop {
        match stream.poll(wait).unwrap() {
            Poll::Pending => pendings += 1,
            Poll::Frame(f) => {
                assert_eq!(clock.elapsed(), Duration::from_nanos(f.timestamp_ns - t0));
                due.push(clock.elapsed());
            }
            Poll::End => break,
        }
    }
    assert_eq!(
        due,
        vec![Duration::from_micros(500), Duration::from_nanos(33_833_333)]
    );
    // Every Pending is one full wait of 0.2 ms: two before frame 0 (at 0.2
    // and 0.4 ms), then ceil(33.333 ms / 0.2 ms) - 1 = 166 before frame 1.
    assert_eq!(pendings, 2 + 166);
    assert!(source.stream(9).is_err(), "camera 9 is not in the session");
}

#[test]
fn a_corrupt_frame_file_ends_its_stream_with_an_error_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("tiny");
    copy_dir(&session_dir("tiny"), &dir);
    std::fs::write(dir.join("cam2/000001.depth.png"), b"not a png").unwrap();
    let source = Box::new(ReplaySource::open(&dir, Pacing::AsFastAsPossible).unwrap());
    for mut stream in source.into_streams().unwrap() {
        let (frames, err) = drain(stream.as_mut(), Duration::ZERO);
        if stream.camera() == 2 {
            assert_eq!(frames.len(), 1, "shot 0 is intact");
            let err = err.expect("the corrupt frame is an error");
            assert!(matches!(err, AcquireError::BadFrame { .. }), "{err:?}");
            let err = err.to_string();
            assert!(
                err.contains("cam2/000001.depth.png") && err.contains("crc32"),
                "{err}"
            );
            assert!(matches!(stream.poll(Duration::ZERO), Ok(Poll::End)));
        } else {
            assert_eq!(frames.len(), 2);
            assert!(err.is_none());
        }
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

#[test]
fn ply_folder_maps_files_to_cameras_in_the_world_frame() {
    let rig = booth6(80, 60);
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let cloud =
        PointCloud::from_positions(vec![Vec3::new(0.0, 0.0, 1.5), Vec3::new(0.1, -0.2, 2.0)]);
    write_cloud_ply(&dir.join("cam0.ply"), &cloud, PlyEncoding::Ascii).unwrap();
    std::fs::create_dir(dir.join("cam3")).unwrap();
    write_cloud_ply(
        &dir.join("cam3/000000.ply"),
        &cloud,
        PlyEncoding::BinaryLittleEndian,
    )
    .unwrap();
    write_cloud_ply(
        &dir.join("cam3/000001.ply"),
        &cloud,
        PlyEncoding::BinaryLittleEndian,
    )
    .unwrap();
    std::fs::write(dir.join("notes.txt"), "operator notes").unwrap();
    let found = read_ply_views(dir, &rig).unwrap();
    let keys: Vec<(usize, u16)> = found.views.iter().map(|v| (v.shot, v.camera)).collect();
    assert_eq!(keys, vec![(0, 0), (0, 3), (1, 3)]);
    assert_eq!(found.ignored, vec![dir.join("notes.txt")]);
    for view in &found.views {
        let camera_to_world = rig.camera(view.camera).unwrap().camera_to_world().unwrap();
        for (p, q) in cloud.positions.iter().zip(&view.cloud.positions) {
            assert!((camera_to_world.apply_point(*p) - *q).length() < 1e-6);
        }
        assert_eq!(view.cloud.camera_ids, Some(vec![view.camera; 2]));
    }

    // Errors name the file and the rule.
    write_cloud_ply(&dir.join("cam9.ply"), &cloud, PlyEncoding::Ascii).unwrap();
    let err = read_ply_views(dir, &rig).unwrap_err().to_string();
    assert!(
        err.contains("cam9.ply") && err.contains("camera 9 is not in rig"),
        "{err}"
    );
    std::fs::remove_file(dir.join("cam9.ply")).unwrap();
    write_cloud_ply(&dir.join("cam3.ply"), &cloud, PlyEncoding::Ascii).unwrap();
    let err = read_ply_views(dir, &rig).unwrap_err().to_string();
    assert!(err.contains("cam3.ply") && err.contains("both"), "{err}");
    std::fs::remove_file(dir.join("cam3.ply")).unwrap();
    std::fs::write(dir.join("scan.ply"), "ply").unwrap();
    let err = read_ply_views(dir, &rig).unwrap_err().to_string();
    assert!(
        err.contains("scan.ply") && err.contains("expected `camN.ply`"),
        "{err}"
    );
    std::fs::remove_file(dir.join("scan.ply")).unwrap();
    std::fs::write(dir.join("cam3/000002.ply"), "ply\nformat ascii 1.0\n").unwrap();
    let err = read_ply_views(dir, &rig).unwrap_err().to_string();
    assert!(err.contains("000002.ply"), "{err}");
    let empty = tempfile::tempdir().unwrap();
    let err = read_ply_views(empty.path(), &rig).unwrap_err().to_string();
    assert!(err.contains("no per-camera PLY cloud"), "{err}");
}

/// A person-sized sphere above the booth floor.
fn scene() -> TriMesh {
    with_floor(&icosphere(Vec3::new(0.0, 1.0, 0.0), 0.3, 2), 1.5)
}

fn small_rig() -> Rig {
    booth6(80, 60)
}

fn sim(options: SimOptions) -> SimulatedRig {
    SimulatedRig::new(&small_rig(), &scene(), options).unwrap()
}

#[test]
fn simulated_rig_delivers_six_cameras_at_30_fps_for_one_second() {
    let options = SimOptions {
        fps: 30.0,
        frames: Some(30),
        jitter_ns: 200_000.0,
        seed: 7,
        ..SimOptions::default()
    };
    let source = Box::new(sim(options));
    assert!(
        source.describe().contains("seed 7"),
        "{}",
        source.describe()
    );
    let streams = source.into_streams().unwrap();
    assert_eq!(streams.len(), 6);
    let started = Instant::now();
    let results: Vec<(u16, Vec<(Frame, Instant)>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = streams
            .into_iter()
            .map(|mut s| {
                scope.spawn(move || {
                    let mut got = Vec::new();
                    loop {
                        match s.poll(Duration::from_millis(20)).unwrap() {
                            Poll::Frame(f) => got.push((f, Instant::now())),
                            Poll::Pending => {}
                            Poll::End => return (s.camera(), got),
                        }
                    }
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let elapsed = started.elapsed();
    let mut assembler = ShotAssembler::new(&[0, 1, 2, 3, 4, 5], AssemblyOptions::default());
    let mut shots = Vec::new();
    for (camera, frames) in &results {
        assert_eq!(frames.len(), 30, "camera {camera}: every frame delivered");
        let seq: Vec<u64> = frames.iter().map(|(f, _)| f.sequence).collect();
        assert_eq!(
            seq,
            (0..30).collect::<Vec<u64>>(),
            "camera {camera}: no gaps"
        );
        assert!(
            frames
                .windows(2)
                .all(|w| w[0].0.timestamp_ns < w[1].0.timestamp_ns),
            "camera {camera}: timestamps strictly increasing"
        );
        let first = &frames[0].0;
        assert_eq!((first.depth.width, first.depth.height), (80, 60));
        assert!(
            first.depth.valid_count() > 100,
            "camera {camera} sees the scene"
        );
        // Fresh sensor noise per frame: no two consecutive frames are equal.
        assert!(
            frames.windows(2).all(|w| w[0].0.depth != w[1].0.depth),
            "camera {camera}: a frame repeats its predecessor's noise"
        );
        // Never early: frame k is delivered no sooner than k / 30 s after start.
        for (k, (_, at)) in frames.iter().enumerate() {
            assert!(
                *at + Duration::from_millis(1)
                    >= started + Duration::from_nanos(k as u64 * 33_333_333)
            );
        }
    }
    assert!(
        elapsed >= Duration::from_nanos(29 * 33_333_333),
        "{elapsed:?}"
    );
    // Assembled in arrival order per camera, the 30 slots make 30 complete shots.
    let now = Instant::now();
    for (_, frames) in results {
        for (frame, _) in frames {
            shots.extend(assembler.push(frame, now));
        }
    }
    shots.extend(assembler.finish());
    assert_eq!(shots.len(), 30);
    assert!(shots.iter().all(|s| s.complete && s.frames.len() == 6));
    assert_eq!(assembler.stats().shots_complete, 30);
}

/// Runs one stream on a manual clock; returns (frame, virtual delivery
/// time) pairs and the ending error.
fn run_manual(options: SimOptions, camera: u16) -> (Vec<(Frame, Duration)>, Option<AcquireError>) {
    let clock = Arc::new(ManualClock::new());
    let rig = sim(options).with_clock(clock.clone());
    let mut stream = rig
        .streams()
        .into_iter()
        .find(|s| s.camera() == camera)
        .unwrap();
    let mut out = Vec::new();
    loop {
        match stream.poll(Duration::from_millis(7)) {
            Ok(Poll::Frame(f)) => out.push((f, clock.elapsed())),
            Ok(Poll::Pending) => {}
            Ok(Poll::End) => return (out, None),
            Err(e) => return (out, Some(e)),
        }
    }
}

fn faulty(faults: Vec<Fault>) -> SimOptions {
    SimOptions {
        fps: 30.0,
        frames: Some(30),
        sensor: false,
        faults,
        ..SimOptions::default()
    }
}

fn due(k: u64) -> Duration {
    Duration::from_nanos((k as f64 * 1e9 / 30.0).round() as u64)
}

#[test]
fn pacing_on_a_manual_clock_is_exact_and_never_drifts() {
    let (frames, err) = run_manual(faulty(vec![]), 1);
    assert!(err.is_none());
    assert_eq!(frames.len(), 30);
    for (k, (f, at)) in frames.iter().enumerate() {
        assert_eq!(
            *at,
            due(k as u64),
            "frame {k} delivered exactly at its slot"
        );
        assert_eq!(
            f.timestamp_ns,
            1_000_000_000 + due(k as u64).as_nanos() as u64
        );
    }
}

#[test]
fn disconnect_fault_errors_at_the_right_frame() {
    let (frames, err) = run_manual(
        faulty(vec![Fault::Disconnect {
            camera: 2,
            at_frame: 5,
        }]),
        2,
    );
    assert_eq!(frames.len(), 5);
    assert_eq!(frames.last().unwrap().0.sequence, 4);
    let err = err.expect("a disconnect");
    assert!(
        matches!(err, AcquireError::Disconnected { camera: 2, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("frame 5"), "{err}");
    // Other cameras are untouched.
    assert_eq!(
        run_manual(
            faulty(vec![Fault::Disconnect {
                camera: 2,
                at_frame: 5
            }]),
            3
        )
        .0
        .len(),
        30
    );
}

#[test]
fn drop_fault_leaves_sequence_gaps() {
    let (frames, _) = run_manual(
        faulty(vec![Fault::Drop {
            camera: 0,
            frames: DropFrames::EveryNth(10),
        }]),
        0,
    );
    let seq: Vec<u64> = frames.iter().map(|(f, _)| f.sequence).collect();
    let expected: Vec<u64> = (0..30).filter(|k| k % 10 != 9).collect();
    assert_eq!(seq, expected);
    let (frames, _) = run_manual(
        faulty(vec![Fault::Drop {
            camera: 0,
            frames: DropFrames::At(vec![0, 17]),
        }]),
        0,
    );
    assert_eq!(frames.len(), 28);
    assert_eq!(frames[0].0.sequence, 1);
    assert!(frames.iter().all(|(f, _)| f.sequence != 17));
    // Timing of the delivered frames is unchanged.
    assert!(frames.iter().all(|(f, at)| *at == due(f.sequence)));
}

#[test]
fn stall_fault_delivers_nothing_for_its_duration() {
    let stall = Duration::from_millis(100);
    let (frames, err) = run_manual(
        faulty(vec![Fault::Stall {
            camera: 4,
            at_frame: 10,
            duration: stall,
        }]),
        4,
    );
    assert!(err.is_none());
    let seq: Vec<u64> = frames.iter().map(|(f, _)| f.sequence).collect();
    // Slots 10, 11, 12 (due 333, 367, 400 ms) fall inside [333 ms, 433 ms).
    let expected: Vec<u64> = (0..30).filter(|k| !(10..13).contains(k)).collect();
    assert_eq!(seq, expected);
    let before = frames.iter().find(|(f, _)| f.sequence == 9).unwrap();
    let after = frames.iter().find(|(f, _)| f.sequence == 13).unwrap();
    assert!(
        after.1 - before.1 >= stall,
        "no frame for the stall's duration"
    );
    assert!(after.0.timestamp_ns - before.0.timestamp_ns >= stall.as_nanos() as u64);
    assert_eq!(after.1, due(13));
}

#[test]
fn corrupt_faults_are_observable() {
    let faults = vec![
        Fault::Corrupt {
            camera: 1,
            at_frame: 3,
            kind: Corruption::WrongSize,
        },
        Fault::Corrupt {
            camera: 1,
            at_frame: 4,
            kind: Corruption::Garbage,
        },
        Fault::Corrupt {
            camera: 1,
            at_frame: 8,
            kind: Corruption::Unreadable,
        },
    ];
    let (frames, err) = run_manual(faulty(faults.clone()), 1);
    assert_eq!(frames.len(), 8);
    let good = &frames[0].0.depth;
    assert_eq!((good.width, good.height), (80, 60));
    let small = &frames[3].0.depth;
    assert_eq!((small.width, small.height), (40, 30), "wrong size frame");
    let garbage = &frames[4].0.depth;
    assert_eq!((garbage.width, garbage.height), (80, 60));
    assert_ne!(garbage, good);
    // Depth max 4 m at 1000 per metre: garbage has values far outside it.
    assert!(garbage.data.iter().filter(|&&d| d > 4000).count() > 3000);
    assert_eq!(&frames[5].0.depth, good, "back to normal after the fault");
    let err = err.expect("unreadable frame").to_string();
    assert!(
        err.contains("simulated camera 1 frame 8") && err.contains("bad frame"),
        "{err}"
    );
    // Seeded: the same garbage again.
    let (again, _) = run_manual(faulty(faults), 1);
    assert_eq!(&again[4].0.depth, garbage);
}

#[test]
fn jitter_is_seeded_bounded_and_keeps_timestamps_increasing() {
    let options = |seed| SimOptions {
        jitter_ns: 1e9, // far above the period: clamped to ±period/3
        seed,
        ..faulty(vec![])
    };
    let (a, _) = run_manual(options(3), 0);
    let (b, _) = run_manual(options(3), 0);
    let (c, _) = run_manual(options(4), 0);
    let ts = |v: &[(Frame, Duration)]| v.iter().map(|(f, _)| f.timestamp_ns).collect::<Vec<_>>();
    assert_eq!(ts(&a), ts(&b), "same seed, same timestamps");
    assert_ne!(ts(&a), ts(&c));
    assert!(ts(&a).windows(2).all(|w| w[0] < w[1]));
    for (f, _) in &a {
        let nominal = 1_000_000_000 + due(f.sequence).as_nanos() as i64;
        assert!((f.timestamp_ns as i64 - nominal).abs() <= 11_111_112);
    }
    // Another camera gets other jitter.
    let (d, _) = run_manual(options(3), 1);
    assert_ne!(ts(&a), ts(&d));
}

#[test]
fn simulated_rig_refuses_bad_parameters_naming_the_field() {
    let bad = |options: SimOptions| {
        SimulatedRig::new(&small_rig(), &scene(), options)
            .unwrap_err()
            .to_string()
    };
    let err = bad(SimOptions {
        fps: 0.0,
        ..SimOptions::default()
    });
    assert!(err.contains("fps = 0"), "{err}");
    let err = bad(SimOptions {
        jitter_ns: f64::NAN,
        ..SimOptions::default()
    });
    assert!(err.contains("jitter_ns = NaN"), "{err}");
    let err = bad(faulty(vec![Fault::Disconnect {
        camera: 6,
        at_frame: 0,
    }]));
    assert!(err.contains("faults.camera = 6"), "{err}");
    let err = bad(faulty(vec![Fault::Drop {
        camera: 0,
        frames: DropFrames::EveryNth(0),
    }]));
    assert!(err.contains("faults.every_nth = 0"), "{err}");
    let mut rig = small_rig();
    rig.cameras[2].fx = -1.0;
    let err = SimulatedRig::new(&rig, &scene(), SimOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("camera 2") && err.contains("fx"), "{err}");
}

#[test]
fn sensor_noise_is_fresh_per_frame_and_seeded_by_camera_and_frame() {
    let options = |seed| SimOptions {
        frames: Some(3),
        sensor: true,
        seed,
        ..SimOptions::default()
    };
    let frames_of = |seed, camera| -> Vec<DepthImage> {
        run_manual(options(seed), camera)
            .0
            .into_iter()
            .map(|(f, _)| f.depth)
            .collect()
    };
    let exact = run_manual(faulty(vec![]), 0).0[0].0.depth.clone();
    let a = frames_of(1, 0);
    assert_eq!(a.len(), 3);
    assert_eq!(a, frames_of(1, 0), "the same seed gives the same frames");
    assert_ne!(a[0], frames_of(2, 0)[0], "another seed, other noise");
    assert_ne!(a[0], exact, "booth6 cameras carry a sensor model");
    assert_ne!(a[0], a[1], "frame 1 has noise of its own");
    assert_ne!(a[1], a[2], "frame 2 has noise of its own");
    // Frame k is the sensor model's per-frame draw k of the camera's view,
    // not the synthetic session's draw of the same seed.
    let rig = small_rig();
    let camera = rig.camera(0).unwrap();
    let scene = scene();
    let view = render_depth(&scene, camera).unwrap();
    let prepared = SensorView::new(&view, &scene, camera).unwrap();
    assert_eq!(a[0], prepared.frame_image(1, 0));
    assert_eq!(a[2], prepared.frame_image(1, 2));
    assert_ne!(a[0], apply_sensor(&view, &scene, camera, 1).unwrap());
    // Another camera of the same seed draws other noise in the same frame.
    let other = rig.camera(1).unwrap();
    let view1 = render_depth(&scene, other).unwrap();
    assert_eq!(
        frames_of(1, 1)[1],
        SensorView::new(&view1, &scene, other)
            .unwrap()
            .frame_image(1, 1)
    );
    // Two frames of the still scene differ as two noise draws do: about
    // the same pixels measured, depths that differ at many of them, no bias.
    let both: Vec<(f64, f64)> = a[0]
        .data
        .iter()
        .zip(&a[1].data)
        .filter(|(x, y)| **x > 0 && **y > 0)
        .map(|(x, y)| (f64::from(*x), f64::from(*y)))
        .collect();
    let valid = |img: &DepthImage| img.data.iter().filter(|&&d| d > 0).count();
    assert!(
        both.len() * 10 >= valid(&a[0]) * 9,
        "{} common pixels",
        both.len()
    );
    let differ = both.iter().filter(|(x, y)| x != y).count();
    let bias_mm = both.iter().map(|(x, y)| x - y).sum::<f64>() / both.len() as f64;
    eprintln!(
        "frames 0 and 1: {} common pixels, {differ} differ, mean difference {bias_mm:.2} mm",
        both.len()
    );
    assert!(
        differ * 10 > both.len(),
        "{differ} of {} differ",
        both.len()
    );
    assert!(bias_mm.abs() < 5.0, "mean difference {bias_mm} mm");
}

#[test]
fn manual_clock_is_a_clock() {
    let clock: Arc<dyn Clock> = Arc::new(ManualClock::new());
    let t = clock.now();
    clock.sleep_until(t + Duration::from_secs(5));
    assert_eq!(clock.now() - t, Duration::from_secs(5));
}
