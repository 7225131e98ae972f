//! Criterion benchmark: encode and decode of a 640×480 16-bit depth PNG.
//!
//! Frames: the real `../shared/realdata/person-depth.png` when present, and
//! a synthetic seeded frame (wall, nearer body blob, noise, 5 % holes).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use scanbooth::io::depth_png::{DepthImage, decode_depth_png, encode_depth_png, read_depth_png};

/// A 640×480 frame: a wall at 2.5 m with a nearer blob, mm, seeded noise,
/// 5 % holes.
fn synthetic_frame(seed: u64) -> DepthImage {
    let (w, h) = (640u32, 480u32);
    let mut state = seed;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let mut img = DepthImage::new(w, h);
    for v in 0..h {
        for u in 0..w {
            let r = next();
            let du = f64::from(u) - 320.0;
            let dv = f64::from(v) - 240.0;
            let body = du * du / (120.0 * 120.0) + dv * dv / (220.0 * 220.0) < 1.0;
            let base = if body {
                1500.0 - 0.5 * (120.0 - du.abs())
            } else {
                2500.0 + 0.2 * f64::from(v)
            };
            let noise = (r % 7) as f64 - 3.0;
            let d = if r % 100 < 5 {
                0
            } else {
                (base + noise) as u16
            };
            img.data[(v * w + u) as usize] = d;
        }
    }
    img
}

/// The real frame if the shared data is there, and always the synthetic one.
fn frames() -> Vec<(DepthImage, &'static str)> {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata/person-depth.png");
    let mut frames = Vec::new();
    match read_depth_png(&path) {
        Ok(img) => frames.push((img, "person-depth")),
        Err(e) => eprintln!("depth_png bench: real frame not used: {e}"),
    }
    frames.push((synthetic_frame(7), "synthetic"));
    frames
}

fn bench_depth_png(c: &mut Criterion) {
    let mut group = c.benchmark_group("depth_png");
    group.measurement_time(Duration::from_secs(8));
    for (img, name) in frames() {
        let png = match encode_depth_png(&img) {
            Ok(p) => p,
            Err(e) => panic!("encoding the benchmark frame failed: {e}"),
        };
        eprintln!(
            "depth_png bench frame {name}: {}x{}, {} bytes encoded",
            img.width,
            img.height,
            png.len()
        );
        group.bench_function(format!("encode_640x480/{name}"), |b| {
            b.iter(|| encode_depth_png(black_box(&img)))
        });
        group.bench_function(format!("decode_640x480/{name}"), |b| {
            b.iter(|| decode_depth_png(black_box(&png), "bench"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_depth_png);
criterion_main!(benches);
