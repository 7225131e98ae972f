//! The report's fit-quality legend, drawn from the preview's own colour map
//! ([`crate::render::ramp`]) and range
//! ([`crate::render::PreviewOptions::max_distance_m`]): a CSS linear
//! gradient through the ramp's stops with tick labels in millimetres.
//!
//! The ramp is linear in RGB between its stops and CSS interpolates a
//! gradient of `rgb()` colours in sRGB between its stops, so the gradient
//! *is* the ramp (the test samples both).

use crate::render::ramp::{STOPS, ramp_color};

/// Ticks of the legend: every quarter of the range, like the preview's bar.
pub const TICKS: usize = 5;

/// One tick: where it sits along the bar (fraction 0..=1) and its label
/// (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct Tick {
    /// Position along the bar, 0 (left) to 1 (right).
    pub fraction: f32,
    /// Distance at the tick (mm).
    pub distance_mm: f32,
    /// The label: whole millimetres, or one decimal when not whole.
    pub label: String,
}

/// The CSS `linear-gradient(to right, …)` of the ramp: one `rgb(r, g, b) p%`
/// per stop of [`STOPS`], the colours taken from [`ramp_color`] at each
/// stop's distance on a range of `max_distance_m` (m).
pub fn css_gradient(max_distance_m: f32) -> String {
    let stops: Vec<String> = STOPS
        .iter()
        .map(|&(t, _)| {
            let [r, g, b] = ramp_color(t * max_distance_m, max_distance_m);
            format!("rgb({r}, {g}, {b}) {}%", fmt_percent(t))
        })
        .collect();
    format!("linear-gradient(to right, {})", stops.join(", "))
}

/// The ticks of a range of `max_distance_m` (m): 0, ¼, ½, ¾ and the whole
/// range.
pub fn ticks(max_distance_m: f32) -> Vec<Tick> {
    (0..TICKS)
        .map(|k| {
            let fraction = k as f32 / (TICKS - 1) as f32;
            let distance_mm = fraction * max_distance_m * 1000.0;
            Tick {
                fraction,
                distance_mm,
                label: format_mm(distance_mm),
            }
        })
        .collect()
}

/// A millimetre label: integer when whole, else one decimal.
pub fn format_mm(mm: f32) -> String {
    if (mm - mm.round()).abs() < 0.05 {
        format!("{}", mm.round() as i64)
    } else {
        format!("{mm:.1}")
    }
}

fn fmt_percent(t: f32) -> String {
    let p = t * 100.0;
    if (p - p.round()).abs() < 1e-4 {
        format!("{}", p.round() as i64)
    } else {
        format!("{p:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What a browser draws at fraction `t` of a gradient through `stops`:
    /// linear sRGB interpolation between the neighbouring stops.
    fn css_sample(stops: &[(f32, [u8; 3])], t: f32) -> [f32; 3] {
        let pair = stops
            .windows(2)
            .find(|w| t <= w[1].0)
            .unwrap_or(&stops[stops.len() - 2..]);
        let ((t0, c0), (t1, c1)) = (pair[0], pair[1]);
        let f = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        [0, 1, 2].map(|k| f32::from(c0[k]) + f * (f32::from(c1[k]) - f32::from(c0[k])))
    }

    #[test]
    fn the_gradient_is_the_preview_ramp_at_every_sampled_distance() {
        let max = 0.020;
        let css = css_gradient(max);
        assert_eq!(
            css,
            "linear-gradient(to right, rgb(0, 160, 70) 0%, rgb(140, 205, 0) 25%, \
             rgb(250, 215, 0) 50%, rgb(250, 120, 0) 75%, rgb(215, 0, 0) 100%)"
        );
        // Parse the stops back out of the CSS and sample it like a browser.
        let stops: Vec<(f32, [u8; 3])> = css
            .trim_start_matches("linear-gradient(to right, ")
            .trim_end_matches(')')
            .split("rgb(")
            .filter(|s| !s.is_empty())
            .map(|s| {
                let (rgb, pct) = s.split_once(')').unwrap();
                let c: Vec<u8> = rgb.split(", ").map(|v| v.parse().unwrap()).collect();
                let p: f32 = pct
                    .trim_matches(|ch: char| ch == ',' || ch == ' ' || ch == '%')
                    .parse()
                    .unwrap();
                (p / 100.0, [c[0], c[1], c[2]])
            })
            .collect();
        assert_eq!(stops.len(), STOPS.len());
        for i in 0..=400 {
            let t = i as f32 / 400.0;
            let css = css_sample(&stops, t);
            let ramp = ramp_color(t * max, max);
            for k in 0..3 {
                assert!(
                    (css[k] - f32::from(ramp[k])).abs() <= 0.5 + 1e-3,
                    "t = {t}: css {css:?} vs ramp {ramp:?}"
                );
            }
        }
    }

    #[test]
    fn ticks_every_quarter_in_millimetres() {
        let labels: Vec<String> = ticks(0.020).into_iter().map(|t| t.label).collect();
        assert_eq!(labels, ["0", "5", "10", "15", "20"]);
        let t = ticks(0.030);
        assert_eq!(t[1].label, "7.5");
        assert_eq!(t[4].fraction, 1.0);
        assert!((t[4].distance_mm - 30.0).abs() < 1e-4);
    }
}
