//! 16-bit depth PNG codec: exact round trip, real sensor files, refusal of
//! every other PNG type, no panic on garbage.

mod common;
use common::SplitMix as Rng;
use common::realdata;
use std::os::unix::fs::PermissionsExt;

use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder};
use scanbooth::error::{Classify, ErrorClass};
use scanbooth::io::depth_png::{
    ColorImage, DepthImage, DepthPngError, MAX_PIXELS, decode_color_png, decode_depth_png,
    encode_color_png, encode_depth_png, read_depth_png, write_depth_png,
};

/// A PNG of any colour type made with the `image` encoder directly.
fn png_of(raw: &[u8], w: u32, h: u32, color: ExtendedColorType) -> Vec<u8> {
    let mut out = Vec::new();
    PngEncoder::new(&mut out)
        .write_image(raw, w, h, color)
        .unwrap();
    out
}

#[test]
fn round_trip_is_exact_for_all_65536_values() {
    // A seeded shuffle of 0..=65535 in a 256x256 image: every value appears once.
    let mut data: Vec<u16> = (0..=u16::MAX).collect();
    let mut rng = Rng(42);
    for i in (1..data.len()).rev() {
        data.swap(i, rng.below(i + 1));
    }
    let img = DepthImage::from_data(256, 256, data).unwrap();
    let back = decode_depth_png(&encode_depth_png(&img).unwrap(), "mem").unwrap();
    assert_eq!(back, img);
    let mut seen = vec![false; 65536];
    back.data.iter().for_each(|&d| seen[d as usize] = true);
    assert!(seen.iter().all(|&s| s));
}

#[test]
fn round_trip_odd_sizes() {
    let mut rng = Rng(7);
    for &(w, h) in &[(1u32, 1u32), (641, 3), (3, 481), (64, 48)] {
        let data = (0..w * h).map(|_| rng.next_u64() as u16).collect();
        let img = DepthImage::from_data(w, h, data).unwrap();
        assert_eq!(
            decode_depth_png(&encode_depth_png(&img).unwrap(), "mem").unwrap(),
            img,
            "{w}x{h}"
        );
    }
}

#[test]
fn real_person_frame_decodes_as_640x480_millimetres() {
    let img = read_depth_png(&realdata("person-depth.png")).unwrap();
    assert_eq!(
        (img.width, img.height, img.data.len()),
        (640, 480, 640 * 480)
    );
    // A person in front of a wall: most pixels measured, all nearer than 3 m.
    assert!(
        img.valid_count() > 640 * 480 / 2,
        "valid {}",
        img.valid_count()
    );
    let max = img.data.iter().copied().max().unwrap();
    assert!(max > 500 && max < 3000, "max {max} mm");
    // Re-encoding is exact too.
    assert_eq!(
        decode_depth_png(&encode_depth_png(&img).unwrap(), "mem").unwrap(),
        img
    );
}

#[test]
fn real_tum_frame_decodes_as_640x480() {
    let img = read_depth_png(&realdata("tum-depth.png")).unwrap();
    assert_eq!((img.width, img.height), (640, 480));
    assert!(img.valid_count() > 0);
    // depth_scale 5000: every value is a depth under 13.1 m; check one pixel converts.
    let (u, v) = (0..640 * 480)
        .map(|i| (i % 640, i / 640))
        .find(|&(u, v)| img.get(u, v) != Some(0))
        .unwrap();
    let d = img.get(u, v).unwrap();
    assert_eq!(img.depth_m(u, v, 5000.0), Some(f64::from(d) / 5000.0));
}

fn assert_wrong_type(png: &[u8], found: &str) {
    let err = decode_depth_png(png, "cam3/000007.depth.png").unwrap_err();
    match &err {
        DepthPngError::WrongColorType {
            file,
            found: f,
            expected,
        } => {
            assert_eq!(file, "cam3/000007.depth.png");
            assert_eq!(f, found);
            assert_eq!(*expected, "16-bit grayscale");
        }
        other => panic!("expected WrongColorType, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("cam3/000007.depth.png")
            && msg.contains(found)
            && msg.contains("16-bit grayscale"),
        "{msg}"
    );
    assert_eq!(err.class(), ErrorClass::BadInput);
}

#[test]
fn eight_bit_gray_png_is_refused() {
    let png = png_of(&[10u8; 12], 4, 3, ExtendedColorType::L8);
    assert_wrong_type(&png, "8-bit grayscale");
}

#[test]
fn colour_pngs_are_refused_as_depth() {
    assert_wrong_type(
        &png_of(&[1u8; 36], 4, 3, ExtendedColorType::Rgb8),
        "8-bit RGB",
    );
    assert_wrong_type(
        &png_of(&[1u8; 48], 4, 3, ExtendedColorType::Rgba8),
        "8-bit RGBA",
    );
    assert_wrong_type(
        &png_of(&[1u8; 72], 4, 3, ExtendedColorType::Rgb16),
        "16-bit RGB",
    );
    assert_wrong_type(
        &png_of(&[1u8; 24], 4, 3, ExtendedColorType::La8),
        "8-bit grayscale+alpha",
    );
}

#[test]
fn depth_png_is_refused_as_colour() {
    let png = encode_depth_png(&DepthImage::new(4, 3)).unwrap();
    let err = decode_color_png(&png, "cam0/000000.color.png").unwrap_err();
    assert!(
        matches!(&err, DepthPngError::WrongColorType { found, expected, .. } if found == "16-bit grayscale" && *expected == "8-bit RGB"),
        "{err:?}"
    );
}

#[test]
fn huge_declared_size_is_refused_before_allocating() {
    let err =
        decode_depth_png(&common::png_header(0, 16, 100_000, 100_000), "huge.png").unwrap_err();
    match &err {
        DepthPngError::TooLarge {
            file,
            width,
            height,
            max_pixels,
        } => {
            assert_eq!(
                (file.as_str(), *width, *height, *max_pixels),
                ("huge.png", 100_000, 100_000, MAX_PIXELS)
            );
        }
        other => panic!("expected TooLarge, got {other:?}"),
    }
    assert!(err.to_string().contains("100000x100000"), "{err}");
    // A plausible size with no image data is malformed, not a panic.
    let err = decode_depth_png(&common::png_header(0, 16, 640, 480), "empty.png").unwrap_err();
    assert!(
        matches!(err, DepthPngError::Malformed { ref file, .. } if file == "empty.png"),
        "{err:?}"
    );
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let err = read_depth_png(std::path::Path::new("/nonexistent/cam9/x.depth.png")).unwrap_err();
    assert!(matches!(err, DepthPngError::Io { .. }), "{err:?}");
    assert!(
        err.to_string().contains("/nonexistent/cam9/x.depth.png"),
        "{err}"
    );
    assert_eq!(err.class(), ErrorClass::BadInput);
}

#[test]
fn write_depth_png_is_private_and_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.depth.png");
    let img = DepthImage::from_data(3, 2, vec![0, 1, 2, 1000, 65535, 7]).unwrap();
    write_depth_png(&path, &img).unwrap();
    assert_eq!(read_depth_png(&path).unwrap(), img);
    assert_eq!(
        std::fs::metadata(&path).unwrap().permissions().mode() & 0o777,
        0o600
    );
}

#[test]
fn colour_round_trip_is_exact() {
    let mut rng = Rng(3);
    let rgb = (0..5 * 4 * 3).map(|_| rng.next_u64() as u8).collect();
    let img = ColorImage::from_rgb(5, 4, rgb).unwrap();
    assert_eq!(
        decode_color_png(&encode_color_png(&img).unwrap(), "c").unwrap(),
        img
    );
}

#[test]
fn inconsistent_image_is_an_encode_error() {
    let img = DepthImage {
        width: 4,
        height: 4,
        data: vec![0; 15],
    };
    let err = encode_depth_png(&img).unwrap_err();
    assert!(
        matches!(
            err,
            DepthPngError::DataLength {
                len: 15,
                expected: 16,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn random_and_mutated_bytes_never_panic() {
    let mut rng = Rng(2024);
    let valid = encode_depth_png(
        &DepthImage::from_data(8, 6, (0..48).map(|i| i * 1000).collect()).unwrap(),
    )
    .unwrap();
    let mut outcomes = [0usize; 2]; // [ok, err]
    for case in 0..4000 {
        let bytes: Vec<u8> = if case < 2000 {
            let len = rng.below(200);
            let mut b: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
            if case % 2 == 0 && len >= 8 {
                b[..8].copy_from_slice(&valid[..8]); // get past the signature check
            }
            b
        } else {
            let mut b = valid.clone();
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(b.len());
                b[i] = rng.next_u64() as u8;
            }
            if case % 3 == 0 {
                b.truncate(rng.below(b.len()));
            }
            b
        };
        match decode_depth_png(&bytes, "fuzz") {
            Ok(img) => {
                assert_eq!(img.data.len(), img.width as usize * img.height as usize);
                outcomes[0] += 1;
            }
            Err(e) => {
                assert!(e.to_string().starts_with("fuzz: "), "{e}");
                outcomes[1] += 1;
            }
        }
        let _ = decode_color_png(&bytes, "fuzz");
    }
    assert_eq!(outcomes[0] + outcomes[1], 4000);
    assert!(
        outcomes[1] > 2000,
        "most garbage must be refused: {outcomes:?}"
    );
}
