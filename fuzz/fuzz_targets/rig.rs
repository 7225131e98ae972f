//! Rig (calibration) file: strict JSON parse plus full validation.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = scanbooth::calib::Rig::from_json_str(text, "fuzz.json");
    }
});
