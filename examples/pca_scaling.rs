//! Scaling measurement of the streaming randomised PCA (docs/model.md, PCA):
//! K synthetic instances of D features generated on the fly by a seeded
//! low-rank + noise source (no K × D buffer), M components, oversampling 10,
//! 2 power iterations. Prints the wall time, the peak RSS (VmHWM) and how
//! well the generating spectrum and directions are recovered.
//!
//! `cargo run --release --example pca_scaling -- [K] [D] [M]`
//! (defaults 10000 120000 100).

use scanbooth::model::pca::{InstanceSource, LowRankSource, Pca};
use std::time::Instant;

fn vm_hwm_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("arguments: K D M (integers)"))
        .collect();
    let k = args.first().copied().unwrap_or(10_000);
    let d = args.get(1).copied().unwrap_or(120_000);
    let m = args.get(2).copied().unwrap_or(100);
    // 150 generating directions, standard deviations decaying from 50 mm.
    let std_devs: Vec<f64> = (0..150).map(|i| 0.05 * 0.97f64.powi(i)).collect();
    let noise = 1e-4;
    let mut src = LowRankSource::new(k, d, &std_devs, noise, 2026).expect("source");
    println!(
        "K = {k} instances, D = {d} features, M = {m} components; f32 data would be {:.2} GB",
        (k * d * 4) as f64 / 1e9
    );
    let before = vm_hwm_kib().unwrap_or(0);
    let t = Instant::now();
    let pca = Pca::fit_randomized(&mut src, m, 10, 2, 7).expect("randomised PCA");
    let secs = t.elapsed().as_secs_f64();
    let hwm = vm_hwm_kib().unwrap_or(0);
    println!(
        "randomised PCA: {secs:.1} s, peak RSS (VmHWM) {:.0} MiB (before the fit {:.0} MiB)",
        hwm as f64 / 1024.0,
        before as f64 / 1024.0
    );
    // Recovery: the sample variances vs the generating ones, and the cosine
    // between component i and generating direction i (distinct variances).
    let basis = src.basis();
    for i in [0, 1, 9, 49, m.min(std_devs.len()) - 1] {
        let b = &basis[i * src.dim()..(i + 1) * src.dim()];
        let cos: f64 = pca
            .component(i)
            .iter()
            .zip(b)
            .map(|(e, &b)| e * f64::from(b))
            .sum();
        let truth = std_devs[i].powi(2) + noise * noise;
        println!(
            "component {i:3}: variance {:.4e} (generating {truth:.4e}, ratio {:.3}), |cos| to its direction {:.4}",
            pca.variances()[i],
            pca.variances()[i] / truth,
            cos.abs()
        );
    }
    let explained: f64 = pca.explained_variance_ratio().iter().sum();
    println!("explained variance of the {m} components: {:.4}", explained);
}
