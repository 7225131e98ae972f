//! Session manifest (`session.json`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = scanbooth::io::session::parse_manifest(data, "session.json");
});
