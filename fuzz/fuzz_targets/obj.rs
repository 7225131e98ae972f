//! OBJ reader (template and mesh files).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = scanbooth::io::obj::parse_obj(data, "fuzz.obj");
});
