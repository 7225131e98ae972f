//! 16-bit grayscale depth PNG (DESIGN.md §3) and the optional 8-bit RGB
//! colour PNG of a session frame.
//!
//! A depth pixel is a raw `u16`: depth in metres = value / `depth_scale`
//! (per camera in the rig file; 1000 = millimetres, TUM data uses 5000);
//! 0 means no measurement. The round trip is exact: every `u16` value is
//! written and read back unchanged. A PNG of any other colour type or bit
//! depth given as depth is an error, never a silent conversion.
//!
//! The PNG header is checked (dimensions, colour type) before any pixel
//! memory is allocated, so a file that declares 100000×100000 pixels is
//! refused with [`DepthPngError::TooLarge`] instead of allocating 20 GB.

use std::io::Cursor;
use std::path::Path;

use image::codecs::png::{CompressionType, FilterType, PngDecoder, PngEncoder};
use image::{ColorType, ExtendedColorType, ImageDecoder, ImageEncoder};

use crate::error::{Classify, ErrorClass, classify_io};

/// Largest image accepted by the decoders (pixels): 100 megapixels.
pub const MAX_PIXELS: u64 = 100_000_000;

/// What the depth decoder expects, as named in error messages.
pub const EXPECTED_DEPTH: &str = "16-bit grayscale";
/// What the colour decoder expects, as named in error messages.
pub const EXPECTED_COLOR: &str = "8-bit RGB";

/// Errors of the depth and colour PNG codecs. Every variant that comes
/// from a file names it (`file` is the path or another label the caller gave).
#[derive(Debug, thiserror::Error)]
pub enum DepthPngError {
    /// The file could not be read or written.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not a well-formed PNG.
    #[error("{file}: not a valid PNG: {message}")]
    Malformed {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// The PNG is well-formed but of the wrong colour type or bit depth.
    #[error("{file}: PNG colour type is {found}, expected {expected}")]
    WrongColorType {
        /// The file.
        file: String,
        /// What the header declares, e.g. `8-bit grayscale`.
        found: String,
        /// What was expected ([`EXPECTED_DEPTH`] or [`EXPECTED_COLOR`]).
        expected: &'static str,
    },
    /// The header declares an image larger than [`MAX_PIXELS`] (or of zero size).
    #[error(
        "{file}: PNG header declares {width}x{height} pixels, accepted are 1 to {max_pixels} pixels"
    )]
    TooLarge {
        /// The file.
        file: String,
        /// Declared width (px).
        width: u32,
        /// Declared height (px).
        height: u32,
        /// The limit (pixels).
        max_pixels: u64,
    },
    /// An in-memory image whose `data` length is not `width × height`.
    #[error("image {width}x{height} has {len} samples, expected {expected}")]
    DataLength {
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
        /// Samples present.
        len: usize,
        /// Samples expected (`width × height`, × 3 for colour).
        expected: u64,
    },
    /// The PNG encoder failed.
    #[error("encoding PNG: {message}")]
    Encode {
        /// The encoder's message.
        message: String,
    },
}

impl Classify for DepthPngError {
    fn class(&self) -> ErrorClass {
        match self {
            DepthPngError::Io { source, .. } => classify_io(source),
            DepthPngError::Malformed { .. }
            | DepthPngError::WrongColorType { .. }
            | DepthPngError::TooLarge { .. } => ErrorClass::BadInput,
            DepthPngError::DataLength { .. } | DepthPngError::Encode { .. } => ErrorClass::Runtime,
        }
    }
}

/// A depth image: row-major raw `u16` samples (`data[v * width + u]`),
/// value = depth (m) × `depth_scale`, 0 = no measurement.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DepthImage {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Row-major raw samples, `width × height` of them.
    pub data: Vec<u16>,
}

impl DepthImage {
    /// An all-zero (no measurement) image of `width × height` pixels.
    pub fn new(width: u32, height: u32) -> DepthImage {
        let len = width as usize * height as usize;
        DepthImage {
            width,
            height,
            data: vec![0; len],
        }
    }

    /// Wraps row-major samples; errors if `data.len() != width × height`.
    pub fn from_data(width: u32, height: u32, data: Vec<u16>) -> Result<DepthImage, DepthPngError> {
        check_len(width, height, data.len(), 1)?;
        Ok(DepthImage {
            width,
            height,
            data,
        })
    }

    /// The raw sample at column `u`, row `v` (px); `None` outside the image.
    pub fn get(&self, u: u32, v: u32) -> Option<u16> {
        if u >= self.width || v >= self.height {
            return None;
        }
        self.data
            .get(v as usize * self.width as usize + u as usize)
            .copied()
    }

    /// Number of pixels with a measurement (non-zero sample).
    pub fn valid_count(&self) -> usize {
        self.data.iter().filter(|&&d| d != 0).count()
    }

    /// Depth in metres at column `u`, row `v`: sample / `depth_scale`.
    /// `None` outside the image, for a 0 sample (no measurement) or a
    /// non-positive `depth_scale`.
    pub fn depth_m(&self, u: u32, v: u32, depth_scale: f64) -> Option<f64> {
        let d = self.get(u, v)?;
        if d == 0 || depth_scale.is_nan() || depth_scale <= 0.0 {
            return None;
        }
        Some(f64::from(d) / depth_scale)
    }
}

/// An 8-bit RGB colour image: row-major `[r, g, b]` triples.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ColorImage {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Row-major RGB bytes, `3 × width × height` of them.
    pub rgb: Vec<u8>,
}

impl ColorImage {
    /// Wraps row-major RGB bytes; errors if `rgb.len() != 3 × width × height`.
    pub fn from_rgb(width: u32, height: u32, rgb: Vec<u8>) -> Result<ColorImage, DepthPngError> {
        check_len(width, height, rgb.len(), 3)?;
        Ok(ColorImage { width, height, rgb })
    }
}

fn check_len(width: u32, height: u32, len: usize, channels: u64) -> Result<(), DepthPngError> {
    let expected = u64::from(width) * u64::from(height) * channels;
    if len as u64 != expected {
        return Err(DepthPngError::DataLength {
            width,
            height,
            len,
            expected,
        });
    }
    Ok(())
}

/// The fields of a PNG's IHDR chunk that decide whether we accept it.
struct PngHeader {
    width: u32,
    height: u32,
    bit_depth: u8,
    color_type: u8,
}

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// Reads the IHDR chunk (always the first chunk) without allocating.
fn read_header(bytes: &[u8], file: &str) -> Result<PngHeader, DepthPngError> {
    let malformed = |message: &str| DepthPngError::Malformed {
        file: file.to_string(),
        message: message.to_string(),
    };
    if bytes.len() < 8 || bytes[..8] != PNG_SIGNATURE {
        return Err(malformed("missing PNG signature"));
    }
    // 8 signature + 4 length + 4 type + 13 IHDR data.
    let ihdr = bytes
        .get(8..29)
        .ok_or_else(|| malformed("file ends inside the IHDR chunk"))?;
    if ihdr[0..4] != [0, 0, 0, 13] || &ihdr[4..8] != b"IHDR" {
        return Err(malformed("first chunk is not a 13-byte IHDR"));
    }
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    Ok(PngHeader {
        width: be(&ihdr[8..12]),
        height: be(&ihdr[12..16]),
        bit_depth: ihdr[16],
        color_type: ihdr[17],
    })
}

/// Human name of a PNG colour type / bit depth pair, e.g. `8-bit RGB`.
fn describe(bit_depth: u8, color_type: u8) -> String {
    let kind = match color_type {
        0 => "grayscale",
        2 => "RGB",
        3 => "palette",
        4 => "grayscale+alpha",
        6 => "RGBA",
        _ => return format!("{bit_depth}-bit unknown colour type {color_type}"),
    };
    format!("{bit_depth}-bit {kind}")
}

/// Checks size and colour type from the header, then decodes with `image`.
fn decode_checked(
    bytes: &[u8],
    file: &str,
    want_depth: u8,
    want_type: u8,
    want_color: ColorType,
    expected: &'static str,
) -> Result<(u32, u32, Vec<u8>), DepthPngError> {
    let header = read_header(bytes, file)?;
    let pixels = u64::from(header.width) * u64::from(header.height);
    if pixels == 0 || pixels > MAX_PIXELS {
        return Err(DepthPngError::TooLarge {
            file: file.to_string(),
            width: header.width,
            height: header.height,
            max_pixels: MAX_PIXELS,
        });
    }
    if header.bit_depth != want_depth || header.color_type != want_type {
        return Err(DepthPngError::WrongColorType {
            file: file.to_string(),
            found: describe(header.bit_depth, header.color_type),
            expected,
        });
    }
    let malformed = |e: image::ImageError| DepthPngError::Malformed {
        file: file.to_string(),
        message: e.to_string(),
    };
    let decoder = PngDecoder::new(Cursor::new(bytes)).map_err(malformed)?;
    if decoder.color_type() != want_color {
        // E.g. a tRNS chunk turns grayscale into grayscale+alpha.
        return Err(DepthPngError::WrongColorType {
            file: file.to_string(),
            found: format!("{:?} after transparency expansion", decoder.color_type()),
            expected,
        });
    }
    let (width, height) = decoder.dimensions();
    let total = usize::try_from(decoder.total_bytes()).map_err(|_| DepthPngError::TooLarge {
        file: file.to_string(),
        width,
        height,
        max_pixels: MAX_PIXELS,
    })?;
    let mut buf = vec![0u8; total];
    decoder.read_image(&mut buf).map_err(malformed)?;
    Ok((width, height, buf))
}

/// Decodes a 16-bit grayscale PNG held in memory. `file` names the source in
/// errors (a path or a label such as `cam2/000003.depth.png`).
pub fn decode_depth_png(bytes: &[u8], file: &str) -> Result<DepthImage, DepthPngError> {
    let (width, height, buf) = decode_checked(bytes, file, 16, 0, ColorType::L16, EXPECTED_DEPTH)?;
    // `image` hands out 16-bit samples in native byte order.
    let data = buf
        .chunks_exact(2)
        .map(|c| u16::from_ne_bytes([c[0], c[1]]))
        .collect();
    DepthImage::from_data(width, height, data)
}

/// Reads and decodes a 16-bit grayscale depth PNG file.
pub fn read_depth_png(path: &Path) -> Result<DepthImage, DepthPngError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| DepthPngError::Io {
        file: file.clone(),
        source,
    })?;
    decode_depth_png(&bytes, &file)
}

/// Encodes a depth image as a 16-bit grayscale PNG (fast compression,
/// adaptive filtering).
pub fn encode_depth_png(img: &DepthImage) -> Result<Vec<u8>, DepthPngError> {
    check_len(img.width, img.height, img.data.len(), 1)?;
    // `image` takes 16-bit samples in native byte order.
    let mut raw = Vec::with_capacity(img.data.len() * 2);
    for d in &img.data {
        raw.extend_from_slice(&d.to_ne_bytes());
    }
    encode(&raw, img.width, img.height, ExtendedColorType::L16)
}

/// Encodes and writes a depth PNG atomically ([`crate::io::atomic::write_atomic`]:
/// temporary name, fsync, rename, mode 0600).
pub fn write_depth_png(path: &Path, img: &DepthImage) -> Result<(), DepthPngError> {
    let bytes = encode_depth_png(img)?;
    crate::io::atomic::write_atomic(path, &bytes).map_err(|source| DepthPngError::Io {
        file: path.display().to_string(),
        source,
    })
}

/// Decodes an 8-bit RGB PNG held in memory (`file` names it in errors).
pub fn decode_color_png(bytes: &[u8], file: &str) -> Result<ColorImage, DepthPngError> {
    let (width, height, rgb) = decode_checked(bytes, file, 8, 2, ColorType::Rgb8, EXPECTED_COLOR)?;
    ColorImage::from_rgb(width, height, rgb)
}

/// Reads and decodes an 8-bit RGB colour PNG file.
pub fn read_color_png(path: &Path) -> Result<ColorImage, DepthPngError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| DepthPngError::Io {
        file: file.clone(),
        source,
    })?;
    decode_color_png(&bytes, &file)
}

/// Encodes a colour image as an 8-bit RGB PNG (fast compression).
pub fn encode_color_png(img: &ColorImage) -> Result<Vec<u8>, DepthPngError> {
    check_len(img.width, img.height, img.rgb.len(), 3)?;
    encode(&img.rgb, img.width, img.height, ExtendedColorType::Rgb8)
}

fn encode(
    raw: &[u8],
    width: u32,
    height: u32,
    color: ExtendedColorType,
) -> Result<Vec<u8>, DepthPngError> {
    let mut out = Vec::with_capacity(raw.len() / 2 + 1024);
    let encoder =
        PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive);
    encoder
        .write_image(raw, width, height, color)
        .map_err(|e| DepthPngError::Encode {
            message: e.to_string(),
        })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn describe_names_colour_types() {
        assert_eq!(describe(8, 0), "8-bit grayscale");
        assert_eq!(describe(16, 2), "16-bit RGB");
        assert_eq!(describe(8, 6), "8-bit RGBA");
        assert_eq!(describe(8, 9), "8-bit unknown colour type 9");
    }

    #[test]
    fn depth_accessors() {
        let mut img = DepthImage::new(3, 2);
        img.data[3 + 2] = 1500; // u = 2, v = 1
        assert_eq!(img.get(2, 1), Some(1500));
        assert_eq!(img.get(3, 0), None);
        assert_eq!(img.valid_count(), 1);
        assert_eq!(img.depth_m(2, 1, 1000.0), Some(1.5));
        assert_eq!(img.depth_m(0, 0, 1000.0), None);
        assert_eq!(img.depth_m(2, 1, 0.0), None);
        assert!(DepthImage::from_data(2, 2, vec![0; 3]).is_err());
    }

    #[test]
    fn truncated_header_is_malformed() {
        let err = read_header(&PNG_SIGNATURE, "x.png").err();
        assert!(
            matches!(err, Some(DepthPngError::Malformed { ref message, .. }) if message.contains("IHDR"))
        );
    }
}
