//! The distance colour ramp of the preview: green (on the surface) through
//! yellow (half the range) to red (the range and beyond).
//!
//! Stops, for the default range of 20 mm: 0 mm (0, 160, 70) green, 5 mm
//! (140, 205, 0), 10 mm (250, 215, 0) yellow, 15 mm (250, 120, 0) orange,
//! 20 mm (215, 0, 0) red; linear in RGB between stops, clamped outside.

/// The ramp's colour stops as (fraction of the range, RGB).
pub const STOPS: [(f32, [u8; 3]); 5] = [
    (0.0, [0, 160, 70]),
    (0.25, [140, 205, 0]),
    (0.5, [250, 215, 0]),
    (0.75, [250, 120, 0]),
    (1.0, [215, 0, 0]),
];

/// The colour of a distance `distance_m` (m) on a ramp from 0 to
/// `max_distance_m` (m, > 0). Negative distances clamp to the first stop,
/// distances beyond the range (and NaN) to the last.
pub fn ramp_color(distance_m: f32, max_distance_m: f32) -> [u8; 3] {
    let t = distance_m / max_distance_m;
    if t.is_nan() || t >= 1.0 {
        return STOPS[STOPS.len() - 1].1;
    }
    if t <= 0.0 {
        return STOPS[0].1;
    }
    for pair in STOPS.windows(2) {
        let ((t0, c0), (t1, c1)) = (pair[0], pair[1]);
        if t <= t1 {
            let f = (t - t0) / (t1 - t0);
            let mut out = [0u8; 3];
            for k in 0..3 {
                let v = f32::from(c0[k]) + f * (f32::from(c1[k]) - f32::from(c0[k]));
                out[k] = v.round().clamp(0.0, 255.0) as u8;
            }
            return out;
        }
    }
    STOPS[STOPS.len() - 1].1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stops_are_hit_exactly_and_the_ends_clamp() {
        assert_eq!(ramp_color(0.0, 0.02), [0, 160, 70]);
        assert_eq!(ramp_color(0.010, 0.02), [250, 215, 0]);
        assert_eq!(ramp_color(0.020, 0.02), [215, 0, 0]);
        assert_eq!(ramp_color(0.5, 0.02), [215, 0, 0]);
        assert_eq!(ramp_color(-0.001, 0.02), [0, 160, 70]);
        assert_eq!(ramp_color(f32::NAN, 0.02), [215, 0, 0]);
        // Halfway between the 10 and 15 mm stops.
        assert_eq!(ramp_color(0.0125, 0.02), [250, 168, 0]);
    }
}
