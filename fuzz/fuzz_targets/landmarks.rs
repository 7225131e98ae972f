//! Landmark files of `scanbooth register --landmarks`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = scanbooth::register::larap::batch::parse_landmarks(text, "fuzz.json", 13_380);
    }
});
