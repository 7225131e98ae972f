//! PLY reader: any bytes must give a cloud/mesh or an error, never a panic
//! or an allocation sized by an unchecked header.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = scanbooth::io::ply::parse_ply(data, "fuzz.ply");
});
