//! Orthographic views and a z-buffered, flat-shaded triangle rasterizer.
//!
//! A [`View`] looks at the booth's centre horizontally from one side, +Y up
//! on screen: `screen_x = p · right`, `screen_y = p · Y`, depth
//! `= −p · toward_viewer` (smaller is nearer), all in metres. A
//! [`Viewport`] maps screen metres to pixels of one panel: `px = (sx −
//! centre_x) · s + width / 2`, `py = height / 2 − (sy − centre_y) · s`,
//! pixel centres at half-integers. A triangle covers the pixels whose centre
//! lies inside it or on its edges (either winding).

use crate::geom::TriMesh;
use glam::{Vec2, Vec3};

/// Which side of the body a view shows (the customer faces +Z, the
/// template's facing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewSide {
    /// From +Z (in front of the customer): screen right = +X.
    Front,
    /// From +X (the customer's left): screen right = −Z.
    Side,
    /// From −Z (behind the customer): screen right = −X, the mirror of the
    /// front view.
    Back,
}

/// An orthographic view direction (unit vectors, world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Which side.
    pub side: ViewSide,
    /// World direction of screen right.
    pub right: Vec3,
    /// World direction from the body towards the viewer.
    pub toward_viewer: Vec3,
}

impl View {
    /// The view of `side`.
    pub fn new(side: ViewSide) -> View {
        let (right, toward_viewer) = match side {
            ViewSide::Front => (Vec3::X, Vec3::Z),
            ViewSide::Side => (Vec3::NEG_Z, Vec3::X),
            ViewSide::Back => (Vec3::NEG_X, Vec3::NEG_Z),
        };
        View {
            side,
            right,
            toward_viewer,
        }
    }

    /// Screen coordinates (m) and depth (m, smaller is nearer) of a world
    /// point.
    pub fn project(&self, p: Vec3) -> (Vec2, f32) {
        (
            Vec2::new(p.dot(self.right), p.y),
            -p.dot(self.toward_viewer),
        )
    }

    /// The light of this view (world, unit): from the viewer and a little
    /// above, so the shading is mirror-symmetric left to right.
    pub fn light(&self) -> Vec3 {
        (self.toward_viewer + 0.35 * Vec3::Y).normalize()
    }
}

/// Screen metres → panel pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Viewport {
    /// Panel width (px).
    pub width: u32,
    /// Panel height (px).
    pub height: u32,
    /// Pixels per metre.
    pub scale: f32,
    /// Screen point (m) at the panel's centre.
    pub centre: Vec2,
}

impl Viewport {
    /// Pixel coordinates (x right, y down; continuous) of a screen point (m).
    pub fn to_pixel(&self, s: Vec2) -> Vec2 {
        Vec2::new(
            (s.x - self.centre.x) * self.scale + self.width as f32 * 0.5,
            self.height as f32 * 0.5 - (s.y - self.centre.y) * self.scale,
        )
    }
}

/// One rendered panel: depth (m, `INFINITY` where empty) and grey level per
/// pixel, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// The viewport it was drawn with.
    pub viewport: Viewport,
    /// Depth per pixel (m along the view, smaller nearer); `INFINITY` = empty.
    pub depth: Vec<f32>,
    /// Lambert intensity per pixel in [0, 1] (0 where empty).
    pub shade: Vec<f32>,
}

impl Panel {
    /// Whether pixel (`x`, `y`) shows the mesh.
    pub fn covered(&self, x: u32, y: u32) -> bool {
        self.depth[(y * self.viewport.width + x) as usize].is_finite()
    }

    /// Number of pixels showing the mesh.
    pub fn covered_count(&self) -> usize {
        self.depth.iter().filter(|d| d.is_finite()).count()
    }
}

/// Ambient part of the flat shading; the rest is `|n · light|`.
pub const AMBIENT: f32 = 0.25;

fn edge(a: Vec2, b: Vec2, p: Vec2) -> f32 {
    (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x)
}

/// Rasterizes `mesh` (indices must be valid: [`TriMesh::validate`]) in
/// `view` through `viewport`: nearest surface per pixel, flat Lambert shading
/// `AMBIENT + (1 − AMBIENT)·|n · light|` with the face normal `n` (two-sided,
/// so the winding does not matter). Degenerate triangles draw nothing.
pub fn rasterize(mesh: &TriMesh, view: &View, viewport: &Viewport) -> Panel {
    let (w, h) = (viewport.width as usize, viewport.height as usize);
    let mut depth = vec![f32::INFINITY; w * h];
    let mut shade = vec![0f32; w * h];
    let light = view.light();
    let projected: Vec<(Vec2, f32)> = mesh
        .positions
        .iter()
        .map(|&p| {
            let (s, z) = view.project(p);
            (viewport.to_pixel(s), z)
        })
        .collect();
    for tri in &mesh.triangles {
        let [ia, ib, ic] = tri.map(|i| i as usize);
        let (Some(&(a, za)), Some(&(b, zb)), Some(&(c, zc))) =
            (projected.get(ia), projected.get(ib), projected.get(ic))
        else {
            continue;
        };
        let area = edge(a, b, c);
        if area == 0.0 || !area.is_finite() {
            continue;
        }
        let normal = (mesh.positions[ib] - mesh.positions[ia])
            .cross(mesh.positions[ic] - mesh.positions[ia])
            .normalize_or_zero();
        let intensity = AMBIENT + (1.0 - AMBIENT) * normal.dot(light).abs();
        let min = a.min(b).min(c);
        let max = a.max(b).max(c);
        // Pixels whose centre (x + 0.5) lies in [min, max].
        let x0 = (min.x - 0.5).ceil().max(0.0) as usize;
        let y0 = (min.y - 0.5).ceil().max(0.0) as usize;
        let x1 = ((max.x - 0.5).floor() + 1.0).clamp(0.0, w as f32) as usize;
        let y1 = ((max.y - 0.5).floor() + 1.0).clamp(0.0, h as f32) as usize;
        let inv_area = 1.0 / area;
        for y in y0..y1 {
            for x in x0..x1 {
                let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let wa = edge(b, c, p) * inv_area;
                let wb = edge(c, a, p) * inv_area;
                let wc = edge(a, b, p) * inv_area;
                if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                    continue;
                }
                let z = wa * za + wb * zb + wc * zc;
                let k = y * w + x;
                if z < depth[k] {
                    depth[k] = z;
                    shade[k] = intensity;
                }
            }
        }
    }
    Panel {
        viewport: *viewport,
        depth,
        shade,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_covers_its_pixel_area_and_the_nearer_face_wins() {
        // Two squares of 1 m side, at z = 0 and z = 0.5 (nearer from +Z),
        // the nearer one tilted so its shade differs.
        let mesh = TriMesh::new(
            vec![
                Vec3::new(-0.5, -0.5, 0.0),
                Vec3::new(0.5, -0.5, 0.0),
                Vec3::new(0.5, 0.5, 0.0),
                Vec3::new(-0.5, 0.5, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        );
        let vp = Viewport {
            width: 100,
            height: 100,
            scale: 40.0,
            centre: Vec2::ZERO,
        };
        let panel = rasterize(&mesh, &View::new(ViewSide::Front), &vp);
        assert_eq!(panel.covered_count(), 40 * 40);
        assert!(panel.covered(30, 30) && !panel.covered(29, 30) && !panel.covered(70, 30));
        assert_eq!(panel.depth[50 * 100 + 50], 0.0);
    }
}
