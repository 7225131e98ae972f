//! The operator's preview: the fitted body from the front, the side and the
//! back, side by side, with the scan points on top coloured by their
//! distance to the body, and a legend bar in millimetres.
//!
//! Layout (default 1200×700 px): a label band (`LABEL_BAND` px) with
//! `FRONT`, `SIDE`, `BACK` centred over three equal panels; the panels
//! (orthographic, +Y up, one scale for all three, fitted to the mesh's
//! bounds with a margin); a legend band (`LEGEND_BAND` px) with the colour
//! bar from 0 to [`PreviewOptions::max_distance_m`], ticks every quarter,
//! labels in mm, and (right of the bar, in mm) the scan's mean and
//! 95th-percentile distances.
//!
//! Scan points are splatted as small squares after the mesh; a point is
//! hidden where it lies more than [`PreviewOptions::depth_tolerance_m`]
//! behind the mesh's surface in that pixel, and nearer points cover farther
//! ones.

use super::RenderError;
use super::distance::SurfaceDistance;
use super::font::{draw_text, text_width};
use super::ramp::ramp_color;
use super::raster::{Panel, View, ViewSide, Viewport, rasterize};
use crate::geom::{Aabb, PointCloud, TriMesh};
use glam::{Vec2, Vec3};
use image::{Rgb, RgbImage};
use std::path::Path;

/// Height of the band above the panels holding the view names (px).
pub const LABEL_BAND: u32 = 24;
/// Height of the legend band below the panels (px).
pub const LEGEND_BAND: u32 = 60;
/// The views, left to right.
pub const VIEWS: [ViewSide; 3] = [ViewSide::Front, ViewSide::Side, ViewSide::Back];

/// Options of [`render_preview`].
#[derive(Debug, Clone, PartialEq)]
pub struct PreviewOptions {
    /// Image width (px, ≥ 96); each of the three panels is a third of it.
    pub width: u32,
    /// Image height (px, ≥ `LABEL_BAND + LEGEND_BAND + 32`).
    pub height: u32,
    /// Free border around the body in each panel, as a fraction of the
    /// panel's smaller side (in [0, 0.45]).
    pub margin: f32,
    /// Distance at the red end of the colour ramp (m, > 0); farther points
    /// are drawn red too.
    pub max_distance_m: f32,
    /// How far behind the mesh's surface a point may lie and still show (m, ≥ 0).
    pub depth_tolerance_m: f32,
    /// Half-size of a point's square splat (px): 1 draws 3×3 pixels.
    pub point_half_size_px: u32,
    /// Background colour.
    pub background: [u8; 3],
    /// Grey of the mesh at full light (the shade scales it).
    pub mesh_grey: u8,
    /// Colour of the text and ticks.
    pub ink: [u8; 3],
}

impl Default for PreviewOptions {
    fn default() -> Self {
        PreviewOptions {
            width: 1200,
            height: 700,
            margin: 0.04,
            max_distance_m: 0.020,
            depth_tolerance_m: 0.010,
            point_half_size_px: 1,
            background: [255, 255, 255],
            mesh_grey: 220,
            ink: [20, 20, 20],
        }
    }
}

impl PreviewOptions {
    /// Checks every option; the error names it.
    pub fn validate(&self) -> Result<(), RenderError> {
        let bad = |field, reason: String| Err(RenderError::BadOptions { field, reason });
        if !(96..=16384).contains(&self.width) {
            return bad(
                "width",
                format!("expected 96..=16384 px, found {}", self.width),
            );
        }
        let min_h = LABEL_BAND + LEGEND_BAND + 32;
        if !(min_h..=16384).contains(&self.height) {
            return bad(
                "height",
                format!("expected {min_h}..=16384 px, found {}", self.height),
            );
        }
        if !(0.0..=0.45).contains(&self.margin) {
            return bad(
                "margin",
                format!("expected 0..=0.45, found {}", self.margin),
            );
        }
        if !(self.max_distance_m > 0.0 && self.max_distance_m.is_finite()) {
            return bad(
                "max_distance_m",
                format!(
                    "expected a finite distance > 0 m, found {}",
                    self.max_distance_m
                ),
            );
        }
        if !(self.depth_tolerance_m >= 0.0 && self.depth_tolerance_m.is_finite()) {
            return bad(
                "depth_tolerance_m",
                format!(
                    "expected a finite distance ≥ 0 m, found {}",
                    self.depth_tolerance_m
                ),
            );
        }
        if self.point_half_size_px > 16 {
            return bad(
                "point_half_size_px",
                format!("expected 0..=16 px, found {}", self.point_half_size_px),
            );
        }
        if self.mesh_grey == 0 {
            return bad("mesh_grey", "expected a grey level above 0".into());
        }
        Ok(())
    }
}

/// Where the three panels lie in the image and how they map the world.
#[derive(Debug, Clone, PartialEq)]
pub struct PreviewLayout {
    /// Pixels per metre, common to the three views.
    pub pixels_per_metre: f32,
    /// Per view (front, side, back): the view, its viewport, and the pixel
    /// position of the panel's top-left corner in the image.
    pub panels: Vec<(View, Viewport, [u32; 2])>,
}

/// The layout for a body with `bounds` (world, m): the largest scale at
/// which the body's height and its widths in every view fit the panels
/// inside the margin, each panel centred on the bounds.
pub fn preview_layout(
    bounds: &Aabb,
    options: &PreviewOptions,
) -> Result<PreviewLayout, RenderError> {
    options.validate()?;
    let panel_w = options.width / 3;
    let panel_h = options.height - LABEL_BAND - LEGEND_BAND;
    let margin = options.margin * panel_w.min(panel_h) as f32;
    let size = bounds.size();
    if !size.is_finite() {
        return Err(RenderError::BadMesh {
            field: "positions".into(),
            reason: "expected finite bounds".into(),
        });
    }
    let widest = size.x.max(size.z).max(1e-6);
    let tallest = size.y.max(1e-6);
    let scale = ((panel_w as f32 - 2.0 * margin) / widest)
        .min((panel_h as f32 - 2.0 * margin) / tallest)
        .max(1e-6);
    let centre = bounds.center();
    let panels = VIEWS
        .iter()
        .enumerate()
        .map(|(k, &side)| {
            let view = View::new(side);
            let (c, _) = view.project(centre);
            let viewport = Viewport {
                width: panel_w,
                height: panel_h,
                scale,
                centre: c,
            };
            (view, viewport, [k as u32 * panel_w, LABEL_BAND])
        })
        .collect();
    Ok(PreviewLayout {
        pixels_per_metre: scale,
        panels,
    })
}

/// Renders the preview of `mesh` (world, m) and, if given, the `scan`
/// points coloured by their distance to the mesh's surface (see the module
/// doc for the layout). Errors: an invalid or empty mesh, a non-finite scan
/// point, options out of range.
pub fn render_preview(
    mesh: &TriMesh,
    scan: Option<&PointCloud>,
    options: &PreviewOptions,
) -> Result<RgbImage, RenderError> {
    options.validate()?;
    super::check_mesh(mesh)?;
    let bounds = mesh.bounds().ok_or_else(|| RenderError::BadMesh {
        field: "positions".into(),
        reason: "expected at least one vertex".into(),
    })?;
    let layout = preview_layout(&bounds, options)?;
    let mut img = RgbImage::from_pixel(options.width, options.height, Rgb(options.background));

    // The scan's distances, once for all views.
    let scan_points: &[Vec3] = scan.map_or(&[], |s| s.positions.as_slice());
    if let Some(index) = scan_points.iter().position(|p| !p.is_finite()) {
        return Err(RenderError::BadScanPoint {
            index,
            value: scan_points[index].to_array(),
        });
    }
    let distances = if scan_points.is_empty() {
        Vec::new()
    } else {
        SurfaceDistance::new(mesh)?.distances(scan_points)
    };

    for (view, viewport, [ox, oy]) in &layout.panels {
        let panel = rasterize(mesh, view, viewport);
        paint_mesh(&mut img, &panel, [*ox, *oy], options);
        splat_points(
            &mut img,
            &panel,
            view,
            [*ox, *oy],
            scan_points,
            &distances,
            options,
        );
        let label = match view.side {
            ViewSide::Front => "FRONT",
            ViewSide::Side => "SIDE",
            ViewSide::Back => "BACK",
        };
        let x = i64::from(*ox) + (i64::from(viewport.width) - i64::from(text_width(label, 2))) / 2;
        draw_text(&mut img, x, 5, label, 2, options.ink);
    }
    draw_legend(&mut img, scan.is_some(), &distances, options);
    Ok(img)
}

fn paint_mesh(img: &mut RgbImage, panel: &Panel, [ox, oy]: [u32; 2], options: &PreviewOptions) {
    let w = panel.viewport.width;
    for y in 0..panel.viewport.height {
        for x in 0..w {
            let k = (y * w + x) as usize;
            if panel.depth[k].is_finite() {
                let g = (f32::from(options.mesh_grey) * panel.shade[k]).round() as u8;
                img.put_pixel(ox + x, oy + y, Rgb([g, g, g]));
            }
        }
    }
}

fn splat_points(
    img: &mut RgbImage,
    panel: &Panel,
    view: &View,
    [ox, oy]: [u32; 2],
    points: &[Vec3],
    distances: &[f32],
    options: &PreviewOptions,
) {
    let vp = &panel.viewport;
    let (w, h) = (i64::from(vp.width), i64::from(vp.height));
    let mut point_depth = vec![f32::INFINITY; (vp.width * vp.height) as usize];
    let r = i64::from(options.point_half_size_px);
    for (p, &d) in points.iter().zip(distances) {
        let (s, z) = view.project(*p);
        let px: Vec2 = vp.to_pixel(s);
        let (cx, cy) = (px.x.floor() as i64, px.y.floor() as i64);
        let color = Rgb(ramp_color(d, options.max_distance_m));
        for y in (cy - r).max(0)..=(cy + r).min(h - 1) {
            for x in (cx - r).max(0)..=(cx + r).min(w - 1) {
                let k = (y * w + x) as usize;
                if z > panel.depth[k] + options.depth_tolerance_m || z >= point_depth[k] {
                    continue;
                }
                point_depth[k] = z;
                img.put_pixel(ox + x as u32, oy + y as u32, color);
            }
        }
    }
}

/// The `q`-quantile (0..=1) of `values` (nearest rank); NaN when empty.
pub fn quantile(values: &[f32], q: f32) -> f32 {
    let mut v: Vec<f32> = values.iter().copied().filter(|d| d.is_finite()).collect();
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    let rank = ((q.clamp(0.0, 1.0) * v.len() as f32).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

fn draw_legend(img: &mut RgbImage, has_scan: bool, distances: &[f32], options: &PreviewOptions) {
    let y0 = i64::from(options.height - LEGEND_BAND);
    let width = i64::from(options.width);
    let bar_w = (width / 2).clamp(40, 600);
    let bar_x0 = (width - bar_w) / 2;
    let bar_y0 = y0 + 10;
    let bar_h = 14;
    let max_mm = options.max_distance_m * 1000.0;
    for x in 0..bar_w {
        let d = options.max_distance_m * x as f32 / (bar_w - 1) as f32;
        let c = Rgb(ramp_color(d, options.max_distance_m));
        for y in bar_y0..bar_y0 + bar_h {
            img.put_pixel((bar_x0 + x) as u32, y as u32, c);
        }
    }
    // Ticks and labels every quarter of the range.
    for q in 0..=4 {
        let x = bar_x0 + (bar_w - 1) * q / 4;
        for y in bar_y0 + bar_h..bar_y0 + bar_h + 4 {
            img.put_pixel(x as u32, y as u32, Rgb(options.ink));
        }
        let mm = max_mm * q as f32 / 4.0;
        let label = format_mm(mm);
        let tx = x - i64::from(text_width(&label, 2)) / 2;
        draw_text(img, tx, bar_y0 + bar_h + 7, &label, 2, options.ink);
    }
    let unit_x = bar_x0 + bar_w + 12;
    draw_text(img, unit_x, bar_y0, "mm", 2, options.ink);
    let title = if has_scan { "SCAN TO BODY" } else { "NO SCAN" };
    let tx = (bar_x0 - 16 - i64::from(text_width(title, 2))).max(2);
    draw_text(img, tx, bar_y0, title, 2, options.ink);
    if has_scan && !distances.is_empty() {
        let finite: Vec<f32> = distances
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .collect();
        let mean = finite.iter().map(|&d| f64::from(d)).sum::<f64>() / finite.len().max(1) as f64;
        let stats = format!(
            "MEAN {:.1} P95 {:.1}",
            mean * 1000.0,
            quantile(&finite, 0.95) * 1000.0
        );
        // Right of the last tick label ("20" reaches ~12 px past the bar).
        draw_text(img, unit_x + 20, bar_y0 + bar_h + 7, &stats, 2, options.ink);
    }
}

/// A millimetre label: integer when whole, else one decimal.
fn format_mm(mm: f32) -> String {
    if (mm - mm.round()).abs() < 0.05 {
        format!("{}", mm.round() as i64)
    } else {
        format!("{mm:.1}")
    }
}

/// Encodes `img` as PNG and writes it to `path` atomically
/// ([`crate::io::atomic::write_atomic`]).
pub fn write_preview_png(path: &Path, img: &RgbImage) -> Result<(), RenderError> {
    let file = path.display().to_string();
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgb8(img.clone())
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .map_err(|source| RenderError::Encode {
            file: file.clone(),
            source,
        })?;
    crate::io::atomic::write_atomic(path, &bytes).map_err(|source| RenderError::Io { file, source })
}
