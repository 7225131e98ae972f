//! PNG plots of the evaluation (the paper's Fig. 5 style): line and point
//! series on linear axes, drawn with plotters' bitmap backend into an RGB
//! buffer and saved with `image` (DESIGN.md §7).
//!
//! Text needs a TrueType font: [`locate_font`] takes `$SCANBOOTH_FONT`, else
//! DejaVu Sans (`/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf`, Debian
//! package `fonts-dejavu-core`). Without one the plot is still drawn — axes,
//! grid and series, no title, tick labels or legend — and [`PlotOutcome`]
//! says so.

use super::EvalError;
use plotters::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Environment variable naming a TTF file to draw text with.
pub const FONT_ENV: &str = "SCANBOOTH_FONT";
/// Where Debian's `fonts-dejavu-core` puts DejaVu Sans.
pub const DEJAVU_SANS: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
/// Pixel size of every plot (width, height).
pub const PLOT_SIZE: (u32, u32) = (900, 600);

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A polyline through the points.
    Line,
    /// A filled circle per point.
    Points,
    /// Both.
    LinePoints,
}

/// One series of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend name (empty: no legend entry).
    pub name: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// How to draw it.
    pub mark: Mark,
    /// Index into the palette (series of one cluster share a colour).
    pub color: usize,
    /// Point radius (px) for `Points` / `LinePoints`.
    pub radius: u32,
}

/// A chart: title, axis labels and series.
#[derive(Debug, Clone)]
pub struct Chart {
    /// Caption above the plot.
    pub title: String,
    /// X axis description.
    pub x_label: String,
    /// Y axis description.
    pub y_label: String,
    /// The series.
    pub series: Vec<Series>,
}

/// What a plot written with [`save_png`] holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct PlotOutcome {
    /// The PNG file.
    pub path: PathBuf,
    /// Whether text (title, ticks, legend) was drawn; `false` when no font
    /// was found.
    pub labelled: bool,
}

/// The font file to use: `$SCANBOOTH_FONT` if set and readable, else DejaVu
/// Sans at its Debian path, else `None`.
pub fn locate_font() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os(FONT_ENV).filter(|p| !p.is_empty()) {
        let p = PathBuf::from(p);
        if p.is_file() {
            return Some(p);
        }
    }
    let p = PathBuf::from(DEJAVU_SANS);
    p.is_file().then_some(p)
}

/// Registers the located font with plotters once per process; whether text
/// can be drawn.
pub fn font_available() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        let Some(path) = locate_font() else {
            return false;
        };
        let Ok(bytes) = std::fs::read(&path) else {
            return false;
        };
        // plotters keeps `&'static` font data for the process lifetime.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
    })
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// The data range of all series with 5 % margins (a flat range is widened).
fn ranges(chart: &Chart) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &chart.series {
        for &(px, py) in &s.points {
            if px.is_finite() && py.is_finite() {
                x = (x.0.min(px), x.1.max(px));
                y = (y.0.min(py), y.1.max(py));
            }
        }
    }
    let pad = |(lo, hi): (f64, f64)| {
        if !lo.is_finite() {
            return (0.0, 1.0);
        }
        let span = if hi > lo { hi - lo } else { lo.abs().max(1.0) };
        (lo - 0.05 * span, hi + 0.05 * span)
    };
    (pad(x), pad(y))
}

/// Draws `chart` into an RGB buffer of [`PLOT_SIZE`]; `text` = draw the
/// title, ticks and legend (needs a registered font).
pub fn render_rgb(chart: &Chart, text: bool) -> Result<Vec<u8>, EvalError> {
    let (w, h) = PLOT_SIZE;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let fail = |e: &dyn std::fmt::Display| EvalError::Plot {
        name: chart.title.clone(),
        reason: e.to_string(),
    };
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let ((x0, x1), (y0, y1)) = ranges(chart);
        let mut builder = ChartBuilder::on(&root);
        builder.margin(20);
        if text {
            builder
                .caption(&chart.title, ("sans-serif", 24))
                .x_label_area_size(45)
                .y_label_area_size(70);
        }
        let mut ctx = builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| fail(&e))?;
        if text {
            ctx.configure_mesh()
                .x_desc(chart.x_label.as_str())
                .y_desc(chart.y_label.as_str())
                .label_style(("sans-serif", 16))
                .draw()
                .map_err(|e| fail(&e))?;
        } else {
            ctx.configure_mesh()
                .x_labels(10)
                .y_labels(10)
                .x_label_formatter(&|_| String::new())
                .y_label_formatter(&|_| String::new())
                .draw()
                .map_err(|e| fail(&e))?;
        }
        for s in &chart.series {
            let c = color(s.color);
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|(a, b)| a.is_finite() && b.is_finite())
                .collect();
            let mut legend_drawn = false;
            if matches!(s.mark, Mark::Line | Mark::LinePoints) {
                let a = ctx
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(|e| fail(&e))?;
                if text && !s.name.is_empty() {
                    a.label(s.name.as_str()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
                    legend_drawn = true;
                }
            }
            if matches!(s.mark, Mark::Points | Mark::LinePoints) {
                let r = s.radius.max(1);
                let a = ctx
                    .draw_series(
                        pts.iter()
                            .map(|&p| Circle::new(p, r, c.filled()))
                            .collect::<Vec<_>>(),
                    )
                    .map_err(|e| fail(&e))?;
                if text && !legend_drawn && !s.name.is_empty() {
                    a.label(s.name.as_str())
                        .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
                }
            }
        }
        if text {
            ctx.configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 16))
                .draw()
                .map_err(|e| fail(&e))?;
        }
        root.present().map_err(|e| fail(&e))?;
    }
    Ok(buf)
}

/// Draws `chart` and writes it as `dir/name.png` (text when a font is
/// found, see the module docs).
pub fn save_png(dir: &Path, name: &str, chart: &Chart) -> Result<PlotOutcome, EvalError> {
    let text = font_available();
    let buf = render_rgb(chart, text)?;
    let (w, h) = PLOT_SIZE;
    let path = dir.join(format!("{name}.png"));
    let img = image::RgbImage::from_raw(w, h, buf).ok_or_else(|| EvalError::Plot {
        name: name.to_string(),
        reason: "buffer size does not match the image".into(),
    })?;
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| EvalError::Plot {
        name: name.to_string(),
        reason: e.to_string(),
    })?;
    crate::io::atomic::write_atomic(&path, &bytes).map_err(|source| EvalError::Io {
        path: path.clone(),
        source,
    })?;
    Ok(PlotOutcome {
        path,
        labelled: text,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart() -> Chart {
        Chart {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![Series {
                name: "a".into(),
                points: vec![(0.0, 0.0), (1.0, 2.0), (2.0, 1.0)],
                mark: Mark::LinePoints,
                color: 1,
                radius: 3,
            }],
        }
    }

    #[test]
    fn unlabelled_plot_draws_the_series_colour() {
        let buf = render_rgb(&chart(), false).unwrap();
        let (w, h) = PLOT_SIZE;
        assert_eq!(buf.len(), (w * h * 3) as usize);
        let red = buf
            .chunks_exact(3)
            .filter(|p| p[0] == 214 && p[1] == 39 && p[2] == 40)
            .count();
        assert!(red > 100, "{red} pixels of the series colour");
    }

    #[test]
    fn ranges_pad_and_widen_flat_data() {
        let mut c = chart();
        c.series[0].points = vec![(1.0, 5.0), (1.0, 5.0)];
        let ((x0, x1), (y0, y1)) = ranges(&c);
        assert!(x0 < 1.0 && x1 > 1.0 && y0 < 5.0 && y1 > 5.0);
    }
}
