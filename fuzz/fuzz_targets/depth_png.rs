//! 16-bit depth and 8-bit colour PNG decoders (session frames).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = scanbooth::io::depth_png::decode_depth_png(data, "fuzz.depth.png");
    let _ = scanbooth::io::depth_png::decode_color_png(data, "fuzz.color.png");
});
