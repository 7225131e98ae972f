//! The simulated rig's fresh sensor noise for every frame:
//! [`SensorView::frame_image`], the sensor model of [`super::sensor`] (steps
//! 1-7, same parameters, same order of effects) drawn with a sampler made
//! for speed. Six 640×480 cameras at 30 fps are 55 million pixels a second;
//! a session's draw ([`SensorView::session_m`], two normals and a uniform
//! per pixel from sequential streams) costs 5-7 ms a frame per camera here,
//! which the booth's two cores cannot spend beside persistence.
//!
//! Per output pixel, one 64-bit draw of [`frame_rng`] (keyed by the seed,
//! the camera and the frame) gives four 16-bit uniforms:
//! - bits 0-15 and 16-31: the lateral jitter offsets `round(σ·n)` of the
//!   two axes, drawn from their exact discrete distribution
//!   (`P(offset ≤ j) = Φ((j + ½)/σ)`, inverse CDF; [`OffsetTable`]);
//! - bits 32-47: the pixel is missing when below `fraction · 2¹⁶`;
//! - bits 48-63: the axial noise's `n ~ N(0, 1)` as the normal quantile at
//!   `(i + ½)/2¹⁶` ([`normal_quantiles`]: ±4.32 at the ends, a variance of
//!   0.99998).
//!
//! Flying pixels draw two uniforms from a stream of their own, as in a
//! session. A pixel with no depth within the jitter's reach draws nothing.
//! Disparity quantisation and storage use a table of the stored value per
//! disparity step. Every probability is exact to 2⁻¹⁶ (the quantisation of
//! the uniforms); the statistics against a session's draw are in
//! tests/synth_render.rs.

use super::raster::depth_to_raw;
use super::sensor::{SensorStream, SensorView, axial_sigma_m};
use crate::io::depth_png::DepthImage;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

// The tables live in their own file; their public paths stay here too.
pub use super::frame_tables::{
    FrameTables, OffsetTable, QUANTILE_SCALE, normal_cdf, normal_quantiles,
};

/// The generator of the simulated rig's draws for one camera and one
/// frame: ChaCha8 keyed by `seed` (bytes 0-7, little endian), `camera_id`
/// (bytes 8-9), the tag `b'F'` (byte 10) and `frame` (bytes 12-19), on the
/// stream of `stream`. The tag keeps every frame's draws apart from the
/// session streams of [`super::sensor::sensor_rng`].
pub fn frame_rng(seed: u64, camera_id: u16, frame: u64, stream: SensorStream) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..10].copy_from_slice(&camera_id.to_le_bytes());
    key[10] = b'F';
    key[12..20].copy_from_slice(&frame.to_le_bytes());
    let mut rng = ChaCha8Rng::from_seed(key);
    rng.set_stream(stream as u64);
    rng
}

impl SensorView {
    /// The depth image the camera stores for frame `frame` of the simulated
    /// rig: a fresh draw of the sensor model (module docs) keyed by `seed`,
    /// the camera and the frame.
    pub fn frame_image(&self, seed: u64, frame: u64) -> DepthImage {
        let camera = &self.camera;
        let s = &camera.sensor;
        let t = &self.frames;
        let quantiles = normal_quantiles();
        let unit = 1.0 / QUANTILE_SCALE;
        let mut bits = frame_rng(seed, camera.id, frame, SensorStream::Jitter);
        let mut flying = frame_rng(seed, camera.id, frame, SensorStream::Flying);
        let (w, h) = (self.width as usize, self.height as usize);
        let (wi, hi) = (w as i64, h as i64);
        let mut data = vec![0u16; w * h];
        for v in 0..h {
            for u in 0..w {
                if !t.reachable[v * w + u] {
                    continue;
                }
                let r = bits.next_u64();
                // 6. random missing (independent of the scene: first).
                if ((r >> 32) as u32 & 0xFFFF) < t.missing_below {
                    continue;
                }
                // 1. lateral jitter: the source pixel.
                let (su, sv) = match &t.offsets {
                    Some(table) => (
                        u as i64 + table.offset(r as u32 & 0xFFFF),
                        v as i64 + table.offset((r >> 16) as u32 & 0xFFFF),
                    ),
                    None => (u as i64, v as i64),
                };
                if su < 0 || sv < 0 || su >= wi || sv >= hi {
                    continue;
                }
                // 2. (grazing-angle dropout) is in the source pixel's z.
                let src = self.source[sv as usize * w + su as usize];
                if src.z <= 0.0 {
                    continue;
                }
                let mut z = f64::from(src.z);
                let mut sigma = f64::from(src.sigma);
                // 3. flying pixels.
                if src.far > 0.0 && flying.random::<f64>() < s.flying_pixel_prob {
                    let blend: f64 = flying.random();
                    z += blend * (f64::from(src.far) - z);
                    sigma = axial_sigma_m(s, z);
                }
                // 4. axial noise.
                z += sigma * unit * f64::from(quantiles[(r >> 48) as usize]);
                if z <= 0.0 {
                    continue;
                }
                // 5. disparity quantisation and 7. storage.
                data[v * w + u] = match &t.disparity {
                    Some(d) => {
                        let k = (d.fb_sub / z + 0.5) as usize;
                        match d.raw.get(k) {
                            Some(&raw) => raw,
                            None => depth_to_raw(d.fb / (k as f64 / d.subpixel), camera),
                        }
                    }
                    None => depth_to_raw(z, camera),
                };
            }
        }
        DepthImage {
            width: self.width,
            height: self.height,
            data,
        }
    }
}
