//! MakeHuman morph target (`.target`, after gunzip) parser.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = scanbooth::body::target::Target::parse(data, "fuzz.target");
});
