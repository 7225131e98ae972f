//! MakeHuman morph-target text (`.target` after gunzip) parser; the seed is a handmade two-line file.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = scanbooth::body::target::Target::parse(data, "fuzz.target");
});
