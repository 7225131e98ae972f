//! Helpers shared by the integration tests (each test file that needs them
//! says `mod common;`).
#![allow(dead_code)]

use std::path::PathBuf;

/// SplitMix64: the tiny seeded generator of the tests (the same seed gives
/// the same stream everywhere).
pub struct SplitMix(pub u64);

impl SplitMix {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// Uniform in [-1, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }
}

/// A path relative to the repository root.
pub fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// A file of the shared real data folder (`../shared/realdata` beside the
/// repository, as CI lays it out). Fails loudly when it is missing: these
/// conformance tests must not pass by skipping.
pub fn realdata(rel: &str) -> PathBuf {
    let path = repo("../shared/realdata").join(rel);
    assert!(
        path.is_file(),
        "shared real data file {} is missing: ../shared/realdata must sit beside the repository",
        path.display()
    );
    path
}
