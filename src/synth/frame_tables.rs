//! The tables the simulated rig's per-frame sampler ([`super::frames`])
//! draws from, made once per camera: the standard normal's CDF and its 2¹⁶
//! quantiles, the inverse CDF of the lateral jitter offset
//! ([`OffsetTable`]), and a camera's [`FrameTables`] (jitter table, missing
//! threshold, stored value per disparity step, the pixels that can measure
//! anything).

use super::raster::depth_to_raw;
use crate::calib::Camera;
use std::sync::OnceLock;

/// 2¹⁶: the resolution of the per-pixel uniforms.
const UNIFORM_STEPS: u32 = 1 << 16;

/// Φ(x), the standard normal CDF: Simpson's rule on the density from −9
/// (where Φ < 10⁻¹⁸) to `x`, 4096 intervals (error below 10⁻¹²).
pub fn normal_cdf(x: f64) -> f64 {
    let lo = -9.0;
    if x <= lo {
        return 0.0;
    }
    if x >= -lo {
        return 1.0;
    }
    let n = 4096;
    let h = (x - lo) / f64::from(n);
    let pdf = |t: f64| (-0.5 * t * t).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let mut sum = pdf(lo) + pdf(x);
    for k in 1..n {
        let t = lo + f64::from(k) * h;
        sum += if k % 2 == 1 { 4.0 } else { 2.0 } * pdf(t);
    }
    sum * h / 3.0
}

/// Scale of [`normal_quantiles`]: a quantile `q` is stored as
/// `round(q · 4096)` (resolution 2.4·10⁻⁴; 128 KB for the table, which a
/// core's cache holds beside the frame).
pub const QUANTILE_SCALE: f64 = 4096.0;

/// The 2¹⁶ normal quantiles `Φ⁻¹((i + ½)/2¹⁶)` in units of
/// 1/[`QUANTILE_SCALE`], made once: Φ tabulated by the trapezoid rule on a
/// 10⁻⁴ grid over [−6, 6] (error below 10⁻⁹) and inverted by linear
/// interpolation.
pub fn normal_quantiles() -> &'static [i16] {
    static TABLE: OnceLock<Vec<i16>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let (lo, h) = (-6.0f64, 1e-4f64);
        let pdf = |t: f64| (-0.5 * t * t).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let n = 120_000usize;
        // Φ(lo) ≈ 9.9e-10: the start of the running integral.
        let mut cdf = Vec::with_capacity(n + 1);
        cdf.push(normal_cdf(lo));
        for k in 0..n {
            let a = lo + k as f64 * h;
            let next = cdf[k] + 0.5 * h * (pdf(a) + pdf(a + h));
            cdf.push(next);
        }
        let mut k = 0usize;
        (0..UNIFORM_STEPS)
            .map(|i| {
                let p = (f64::from(i) + 0.5) / f64::from(UNIFORM_STEPS);
                while k + 1 < n && cdf[k + 1] < p {
                    k += 1;
                }
                let span = cdf[k + 1] - cdf[k];
                let f = if span > 0.0 { (p - cdf[k]) / span } else { 0.0 };
                ((lo + (k as f64 + f.clamp(0.0, 1.0)) * h) * QUANTILE_SCALE).round() as i16
            })
            .collect()
    })
}

/// The inverse CDF of the jitter offset `round(σ·n)`, `n ~ N(0, 1)`, on a
/// 16-bit uniform `x`: the offset is `lowest` plus the number of
/// thresholds `≤ x`.
#[derive(Debug, Clone, PartialEq)]
pub struct OffsetTable {
    lowest: i64,
    thresholds: Vec<u32>,
}

impl OffsetTable {
    /// The table for σ (px, > 0): offsets within ±(⌈6σ⌉ + 1), beyond which
    /// the probability is below 2⁻¹⁶.
    pub fn new(sigma_px: f64) -> OffsetTable {
        let reach = (6.0 * sigma_px).ceil() as i64 + 1;
        let thresholds = (-reach..reach)
            .map(|j| {
                let p = normal_cdf((j as f64 + 0.5) / sigma_px);
                (p * f64::from(UNIFORM_STEPS)).round() as u32
            })
            .collect();
        OffsetTable {
            lowest: -reach,
            thresholds,
        }
    }

    /// The offset for the 16-bit uniform `x` (counted without branches: the
    /// offset is random, a branch on it would mispredict a third of the time).
    pub fn offset(&self, x: u32) -> i64 {
        self.lowest
            + self
                .thresholds
                .iter()
                .map(|&t| i64::from(x >= t))
                .sum::<i64>()
    }

    /// The largest |offset| the table draws.
    pub fn reach(&self) -> i64 {
        (self.lowest..=-self.lowest)
            .filter(|&j| self.probability(j) > 0.0)
            .map(i64::abs)
            .max()
            .unwrap_or(0)
    }

    /// `P(offset = j)` as the table draws it.
    pub fn probability(&self, j: i64) -> f64 {
        let i = j - self.lowest;
        let n = self.thresholds.len() as i64;
        if i < 0 || i > n {
            return 0.0;
        }
        let below = if i == 0 {
            0
        } else {
            self.thresholds[i as usize - 1]
        };
        let upto = if i == n {
            UNIFORM_STEPS
        } else {
            self.thresholds[i as usize]
        };
        f64::from(upto.saturating_sub(below)) / f64::from(UNIFORM_STEPS)
    }
}

/// What a camera's frames need beside the prepared view: the jitter table,
/// the missing threshold, the stored value per disparity step, and which
/// output pixels can measure anything at all.
#[derive(Debug, Clone)]
pub struct FrameTables {
    pub(super) offsets: Option<OffsetTable>,
    pub(super) missing_below: u32,
    pub(super) disparity: Option<DisparitySteps>,
    /// Per output pixel: a source pixel with a depth lies within the
    /// jitter's reach. The others (a third to two thirds of a booth view:
    /// the space above and beside the floor) are 0 in every frame and draw
    /// nothing.
    pub(super) reachable: Vec<bool>,
}

/// Structured light: the stored value of every quantised disparity
/// `k / subpixel` px, `k` = 0, 1, … up to the near end of the depth range.
#[derive(Debug, Clone)]
pub(super) struct DisparitySteps {
    /// `fx · baseline · subpixel`: `k = round(fb_sub / z)`.
    pub(super) fb_sub: f64,
    /// `fx · baseline` (m · px).
    pub(super) fb: f64,
    pub(super) subpixel: f64,
    /// Stored value of step `k` (0 outside the depth range).
    pub(super) raw: Vec<u16>,
}

impl FrameTables {
    /// The tables of `camera`'s sensor model for a view whose source pixels
    /// with a depth are `has_depth` (row-major, `width` per row).
    pub fn new(camera: &Camera, has_depth: &[bool], width: usize) -> FrameTables {
        let s = &camera.sensor;
        let offsets = (s.lateral_jitter_px > 0.0).then(|| OffsetTable::new(s.lateral_jitter_px));
        let reach = offsets.as_ref().map_or(0, OffsetTable::reach) as usize;
        let disparity = s.disparity.as_ref().map(|d| {
            let fb = camera.fx * d.baseline;
            let fb_sub = fb * d.subpixel;
            // Steps up to the near end of the range (at most 2¹⁶; nearer
            // depths are computed as they come).
            let near = camera.depth_min.max(fb_sub / 65_536.0);
            let steps = (fb_sub / near).ceil() as usize + 2;
            let raw = (0..steps)
                .map(|k| {
                    if k == 0 {
                        0
                    } else {
                        depth_to_raw(fb / (k as f64 / d.subpixel), camera)
                    }
                })
                .collect();
            DisparitySteps {
                fb_sub,
                fb,
                subpixel: d.subpixel,
                raw,
            }
        });
        FrameTables {
            offsets,
            reachable: dilate(has_depth, width, reach),
            missing_below: (s.missing_fraction.clamp(0.0, 1.0) * f64::from(UNIFORM_STEPS)).round()
                as u32,
            disparity,
        }
    }
}

/// `mask` grown by `reach` pixels in each direction (a square): true where
/// some true pixel lies within ±`reach` in both coordinates.
fn dilate(mask: &[bool], width: usize, reach: usize) -> Vec<bool> {
    if width == 0 || reach == 0 {
        return mask.to_vec();
    }
    let height = mask.len() / width;
    let grow_rows = |m: &[bool]| -> Vec<bool> {
        let mut out = vec![false; m.len()];
        for v in 0..height {
            let row = &m[v * width..(v + 1) * width];
            for u in 0..width {
                let (a, b) = (u.saturating_sub(reach), (u + reach).min(width - 1));
                out[v * width + u] = row[a..=b].iter().any(|&x| x);
            }
        }
        out
    };
    let rows = grow_rows(mask);
    let mut out = vec![false; mask.len()];
    for v in 0..height {
        let (a, b) = (v.saturating_sub(reach), (v + reach).min(height - 1));
        for u in 0..width {
            out[v * width + u] = (a..=b).any(|r| rows[r * width + u]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dilation_grows_a_pixel_into_a_square_of_its_reach() {
        let mut mask = vec![false; 7 * 5];
        mask[2 * 7 + 3] = true; // (3, 2)
        let grown = dilate(&mask, 7, 1);
        let set: Vec<(usize, usize)> = (0..35)
            .filter(|&k| grown[k])
            .map(|k| (k % 7, k / 7))
            .collect();
        assert_eq!(
            set,
            [
                (2, 1),
                (3, 1),
                (4, 1),
                (2, 2),
                (3, 2),
                (4, 2),
                (2, 3),
                (3, 3),
                (4, 3)
            ]
        );
        assert_eq!(dilate(&mask, 7, 0), mask);
        assert_eq!(OffsetTable::new(0.5).reach(), 2);
    }

    #[test]
    fn normal_cdf_matches_known_values() {
        for (x, phi) in [
            (0.0, 0.5),
            (1.0, 0.841_344_746_068_543),
            (-1.0, 0.158_655_253_931_457),
            (-3.0, 0.001_349_898_031_630_09),
            (2.5, 0.993_790_334_674_224),
        ] {
            assert!(
                (normal_cdf(x) - phi).abs() < 1e-12,
                "Φ({x}) = {}",
                normal_cdf(x)
            );
        }
    }

    #[test]
    fn normal_quantiles_are_the_inverse_cdf_with_unit_variance() {
        let q: Vec<f64> = normal_quantiles()
            .iter()
            .map(|&x| f64::from(x) / QUANTILE_SCALE)
            .collect();
        assert_eq!(q.len(), 65_536);
        // Φ⁻¹(0.5 ± ½·2⁻¹⁶) ≈ ±1.9e-5; Φ⁻¹(0.841344…) = 1.
        assert!(q[32_768].abs() < 3e-4 && (q[32_768] + q[32_767]).abs() < 3e-4);
        let i = (0.841_344_746 * 65_536.0 - 0.5f64).round() as usize;
        assert!((q[i] - 1.0).abs() < 1e-3, "{}", q[i]);
        assert!(q.windows(2).all(|w| w[0] <= w[1]), "non-decreasing");
        // Φ⁻¹(½·2⁻¹⁶) = −4.3249 (Python's statistics.NormalDist).
        assert!((q[0] + 4.3249).abs() < 1e-3, "tail {}", q[0]);
        let n = q.len() as f64;
        let mean = q.iter().sum::<f64>() / n;
        let var = q.iter().map(|x| x * x).sum::<f64>() / n;
        assert!(mean.abs() < 1e-5, "{mean}");
        // The quantiles' variance, exactly: 0.99998 (the cut tails).
        assert!((var - 0.999_98).abs() < 1e-4, "{var}");
    }

    #[test]
    fn the_offset_table_is_the_distribution_of_rounded_normal_offsets() {
        // σ = 0.5 px (booth6): P(0) = P(|n| < 1), P(±1) = P(1 < |n| < 3) / 2.
        let t = OffsetTable::new(0.5);
        assert!((t.probability(0) - 0.682_689_492).abs() < 2e-5);
        assert!((t.probability(1) - 0.157_305_356).abs() < 2e-5);
        assert!((t.probability(-1) - t.probability(1)).abs() < 2e-5);
        let total: f64 = (-10..=10).map(|j| t.probability(j)).sum();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
        assert_eq!(t.offset(32_768), 0);
        // P(±2) = Φ(−3) = 0.00135 (88 of 2¹⁶), P(±3) below 2⁻¹⁶.
        assert!((t.probability(-2) - 88.0 / 65_536.0).abs() < 1e-12);
        assert_eq!(t.probability(3), 0.0);
        assert_eq!(t.offset(0), -2);
        assert_eq!(t.offset(65_535), 2);
        // Counting every 16-bit uniform gives the table's probabilities.
        let mut ones = 0;
        for x in 0..65_536 {
            ones += usize::from(t.offset(x) == 1);
        }
        assert!((ones as f64 / 65_536.0 - t.probability(1)).abs() < 1e-12);
    }
}
