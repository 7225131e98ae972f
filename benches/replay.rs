//! Whole-process benchmark (docs/replay.md, "Speed"): `replay_session` of the demo
//! session (640×480, six cameras) from its PNGs to every output written
//! (merge, fit, measurements, PLY/OBJ/GLB, preview, fit.json, report.html)
//! on the embedded default model with the default options, into a fresh
//! folder under the system temporary directory each iteration (removed
//! after). The goal is below 2 s on 2 cores.
//!
//! Run with `cargo bench --bench replay` (or `--profile test` to reuse the
//! test build).
use criterion::{Criterion, criterion_group, criterion_main};
use scanbooth::model::Model;
use scanbooth::replay::{ReplayOptions, replay_session};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

fn bench_replay(c: &mut Criterion) {
    let session = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/demo");
    let model = Model::embedded_default().expect("embedded default model");
    let options = ReplayOptions::default();
    let root = std::env::temp_dir().join(format!("scanbooth-bench-replay-{}", std::process::id()));
    let mut run = 0usize;
    let mut group = c.benchmark_group("replay");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(40));
    group.bench_function("demo 640x480 to all outputs", |b| {
        b.iter(|| {
            run += 1;
            let out = root.join(run.to_string());
            let report = replay_session(black_box(&session), model, &out, &options).unwrap();
            std::fs::remove_dir_all(&out).ok();
            report.timings.total_ms
        })
    });
    group.finish();
    std::fs::remove_dir_all(&root).ok();
}

criterion_group!(benches, bench_replay);
criterion_main!(benches);
