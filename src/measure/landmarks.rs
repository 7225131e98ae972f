//! Landmarks of the measurements, defined once as vertex indices of the
//! template's skin (*body* indices, 0..13379; in `base.obj` they equal the
//! full indices), so a mesh of the template's topology carries them and no
//! MakeHuman asset is needed at run time (`docs/measurements.md`, version 2).
//!
//! Each constant was found once on the template by a documented rule (the
//! `find_*` functions and [`derive_all`]); a test re-derives them from the
//! assets, so a change of assets is caught.
//!
//! - A **vertex** landmark is one skin vertex (the omphalion, the crotch, the
//!   cervicale, an acromion, a bust point…).
//! - A **joint proxy** is the midpoint of two skin vertices on opposite
//!   sides of a joint: the skin vertices hit by rays from the template's
//!   joint-cube centre in two opposite directions ([`ray_hit`]). On the
//!   template the midpoint lies close to the joint; on a shaped or fitted
//!   body it moves with the skin around the joint.
//!
//! Sides: index 0 is the body's **right** (x < 0: the customer faces +Z,
//! so their right is −X), index 1 the left (its mirror image on the
//! symmetric base mesh, [`mirror_vertex`]).
//!
//! Frame: the template's (m, +Y up, facing +Z).

use crate::body::template::Template;
use glam::Vec3;

/// Number of skin (body) vertices of the template: the vertex count a body
/// mesh must have.
pub const BODY_VERTEX_COUNT: usize = 13380;

/// Two skin vertices whose midpoint stands for a joint (module docs).
pub type Proxy = [u32; 2];

/// Full (= body) index in `base.obj` of the omphalion: the front-midline
/// skin vertex at the bottom of the navel pit
/// ([`find_omphalion`](super::girth::find_omphalion)).
pub const OMPHALION_VERTEX: u32 = 4121;

/// Full (= body) index in `base.obj` of the crotch: the lowest skin vertex
/// on the midline (x = 0).
pub const CROTCH_VERTEX: u32 = 4376;

/// The back-midline vertex at the omphalion's height (nearest in y among
/// the midline skin vertices with z below the omphalion's by 5 cm): with
/// the omphalion it gives the point that picks the torso loop.
pub const WAIST_BACK: u32 = 4188;

/// Cervicale (7th cervical vertebra): the back-midline skin vertex nearest
/// in height to the `joint-neck` cube's centre, behind it.
pub const CERVICALE: u32 = 858;

/// Acromion, [right, left]: the skin vertex hit by a ray straight up (+Y)
/// from the shoulder joint cube.
pub const ACROMION: [u32; 2] = [1547, 8226];

/// Hip joint proxies [right, left]: rays ±Z from the upper-leg joint cube.
pub const HIP: [Proxy; 2] = [[4339, 4242], [10965, 10875]];

/// Knee joint proxies [right, left]: rays +Z (patella) and −Z (hollow of
/// the knee) from the knee joint cube.
pub const KNEE: [Proxy; 2] = [[4631, 4626], [11249, 11244]];

/// Ankle joint proxies [right, left]: rays ±X (the malleoli) from the
/// ankle joint cube.
pub const ANKLE: [Proxy; 2] = [[6346, 6440], [13036, 12943]];

/// Shoulder joint proxies [right, left]: rays ±Z from the shoulder cube.
pub const SHOULDER: [Proxy; 2] = [[1365, 1619], [8057, 8291]];

/// Elbow joint proxies [right, left]: rays +Z (the crook) and −Z
/// (olecranon, the tip of the elbow) from the elbow joint cube.
pub const ELBOW: [Proxy; 2] = [[3879, 3373], [10544, 10041]];

/// Wrist joint proxies [right, left]: rays from the hand joint cube (the
/// wrist) along `±d`, `d` = the unit vector perpendicular to the forearm
/// (elbow cube → hand cube) in the plane of the forearm and +Y
/// ([`wrist_direction`]): the top and bottom of the wrist.
pub const WRIST: [Proxy; 2] = [[3557, 3917], [10225, 10582]];

/// Neck proxy: rays ±Z from the `joint-neck` cube (the neck's base).
pub const NECK: Proxy = [808, 1017];

/// Head proxy: rays ±X from the `joint-head` cube (the sides of the top
/// of the neck, below the ears).
pub const HEAD: Proxy = [12154, 5557];

/// Bust point [right, left]: the most anterior (largest z) skin vertex of
/// the chest (module docs of [`find_bust_point`]).
pub const BUST_POINT: [u32; 2] = [1797, 8469];

/// Under-bust point [right, left]: the bottom of the breast below the bust
/// point ([`find_under_bust`]).
pub const UNDER_BUST: [u32; 2] = [4078, 10730];

/// The cube names (right side) the joint rules use.
pub mod cubes {
    /// Neck base.
    pub const NECK: &str = "joint-neck";
    /// Top of the neck.
    pub const HEAD: &str = "joint-head";
    /// Shoulder (right; the left is the same with `-l-`).
    pub const SHOULDER: &str = "joint-r-shoulder";
    /// Elbow.
    pub const ELBOW: &str = "joint-r-elbow";
    /// Wrist.
    pub const HAND: &str = "joint-r-hand";
    /// Hip.
    pub const HIP: &str = "joint-r-upper-leg";
    /// Knee.
    pub const KNEE: &str = "joint-r-knee";
    /// Ankle.
    pub const ANKLE: &str = "joint-r-ankle";
}

/// Mean of a template group's vertices (m, full mesh), `None` if missing.
pub fn cube_centre(template: &Template, name: &str) -> Option<Vec3> {
    let v = template.group_vertices(name).filter(|v| !v.is_empty())?;
    let f = template.full_positions();
    let s: Vec3 = v.iter().filter_map(|&i| f.get(i as usize)).copied().sum();
    Some(s / v.len() as f32)
}

/// The left-side twin of a right-side cube name (`-r-` → `-l-`).
pub fn left_cube(name: &str) -> String {
    name.replace("-r-", "-l-")
}

/// Body positions of the template's unshaped skin (m).
fn body_positions(template: &Template) -> Vec<Vec3> {
    template.base_body_mesh().positions
}

/// The skin vertex a ray from `origin` along `dir` hits first: among body
/// vertices ahead of the origin within 1.5 cm of the ray, the nearest to the
/// origin; `None` if there is none.
pub fn ray_hit(template: &Template, origin: Vec3, dir: Vec3) -> Option<u32> {
    let d = dir.normalize_or_zero();
    body_positions(template)
        .iter()
        .enumerate()
        .filter_map(|(i, &p)| {
            let t = (p - origin).dot(d);
            let perp = (p - origin - d * t).length();
            (t > 0.0 && perp < 0.015).then_some((t, i as u32))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|h| h.1)
}

/// The body vertex nearest to the mirror image (x → −x) of body vertex
/// `v`: its twin on the symmetric base mesh.
pub fn mirror_vertex(template: &Template, v: u32) -> Option<u32> {
    let p = body_positions(template);
    let q = *p.get(v as usize)?;
    let m = Vec3::new(-q.x, q.y, q.z);
    p.iter()
        .enumerate()
        .min_by(|a, b| a.1.distance(m).total_cmp(&b.1.distance(m)))
        .map(|(i, _)| i as u32)
}

/// The midline (|x| < 1e-6 m) skin vertex nearest in height to `y` among
/// those with z < `z_max`.
pub fn back_midline_at(template: &Template, y: f32, z_max: f32) -> Option<u32> {
    body_positions(template)
        .iter()
        .enumerate()
        .filter(|(_, p)| p.x.abs() < 1e-6 && p.z < z_max)
        .min_by(|a, b| (a.1.y - y).abs().total_cmp(&(b.1.y - y).abs()))
        .map(|(i, _)| i as u32)
}

/// A joint proxy: the ray hits from the cube's centre along `+dir` and
/// `−dir`.
pub fn find_proxy(template: &Template, cube: &str, dir: Vec3) -> Option<Proxy> {
    let c = cube_centre(template, cube)?;
    Some([ray_hit(template, c, dir)?, ray_hit(template, c, -dir)?])
}

/// The ray direction of the [`WRIST`] rule on one side: the unit vector
/// perpendicular to elbow → hand in the plane of that axis and +Y.
pub fn wrist_direction(template: &Template, elbow: &str, hand: &str) -> Option<Vec3> {
    let a = (cube_centre(template, hand)? - cube_centre(template, elbow)?).normalize_or_zero();
    let d = Vec3::Y - a * a.dot(Vec3::Y);
    (d.length() > 1e-3).then(|| d.normalize())
}

fn wrist_proxies(template: &Template) -> Option<Vec<u32>> {
    let mut out = Vec::new();
    for (e, h) in [
        (cubes::ELBOW.to_string(), cubes::HAND.to_string()),
        (left_cube(cubes::ELBOW), left_cube(cubes::HAND)),
    ] {
        let d = wrist_direction(template, &e, &h)?;
        out.extend(find_proxy(template, &h, d)?);
    }
    Some(out)
}

/// [`WAIST_BACK`] by its rule.
pub fn find_waist_back(template: &Template) -> Option<u32> {
    let p = body_positions(template);
    let navel = p.get(OMPHALION_VERTEX as usize)?;
    back_midline_at(template, navel.y, navel.z - 0.05)
}

/// [`CERVICALE`] by its rule.
pub fn find_cervicale(template: &Template) -> Option<u32> {
    let c = cube_centre(template, cubes::NECK)?;
    back_midline_at(template, c.y, c.z)
}

/// [`BUST_POINT`] (right) by its rule: the skin vertex with the largest z
/// among those with x between the right shoulder cube's x and −2 cm, and
/// y between 5 cm below the `joint-spine-1` cube and the shoulder cube
/// (lower down, the belly of the base mesh reaches further forward).
pub fn find_bust_point(template: &Template) -> Option<u32> {
    let sh = cube_centre(template, cubes::SHOULDER)?;
    let lo = cube_centre(template, "joint-spine-1")? - Vec3::new(0.0, 0.05, 0.0);
    body_positions(template)
        .iter()
        .enumerate()
        .filter(|(_, p)| p.x > sh.x && p.x < -0.02 && p.y > lo.y && p.y < sh.y)
        .max_by(|a, b| a.1.z.total_cmp(&b.1.z))
        .map(|(i, _)| i as u32)
}

/// How far below the bust point the [`UNDER_BUST`] rule looks (m).
pub const UNDER_BUST_DROP: f32 = 0.07;

/// [`UNDER_BUST`] (right) by its rule: the base mesh's chest has no crease
/// under the breast (its profile below the bust point has no dip), so the
/// under-bust vertex is the front skin vertex (z > 0) within 1.5 cm of the
/// bust point's x nearest in height to [`UNDER_BUST_DROP`] below it (the
/// vertex then moves with the breast targets of a shaped body).
pub fn find_under_bust(template: &Template) -> Option<u32> {
    let p = body_positions(template);
    let b = *p.get(find_bust_point(template)? as usize)?;
    let y = b.y - UNDER_BUST_DROP;
    p.iter()
        .enumerate()
        .filter(|(_, q)| (q.x - b.x).abs() < 0.015 && q.z > 0.0)
        .min_by(|a, c| (a.1.y - y).abs().total_cmp(&(c.1.y - y).abs()))
        .map(|(i, _)| i as u32)
}

/// All landmarks by their rules, as `(name, vertices)` in the order of the
/// constants; `None` entries where a rule found nothing. The test compares
/// this with the committed constants.
pub fn derive_all(template: &Template) -> Vec<(&'static str, Option<Vec<u32>>)> {
    let pair = |r: Option<u32>| -> Option<Vec<u32>> {
        let r = r?;
        Some(vec![r, mirror_vertex(template, r)?])
    };
    let proxies = |cube: &str, dir: Vec3| -> Option<Vec<u32>> {
        let r = find_proxy(template, cube, dir)?;
        let l = find_proxy(template, &left_cube(cube), dir)?;
        Some(vec![r[0], r[1], l[0], l[1]])
    };
    let acromion =
        cube_centre(template, cubes::SHOULDER).and_then(|c| ray_hit(template, c, Vec3::Y));
    vec![
        ("WAIST_BACK", find_waist_back(template).map(|v| vec![v])),
        ("CERVICALE", find_cervicale(template).map(|v| vec![v])),
        ("ACROMION", pair(acromion)),
        ("HIP", proxies(cubes::HIP, Vec3::Z)),
        ("KNEE", proxies(cubes::KNEE, Vec3::Z)),
        ("ANKLE", proxies(cubes::ANKLE, Vec3::X)),
        ("SHOULDER", proxies(cubes::SHOULDER, Vec3::Z)),
        ("ELBOW", proxies(cubes::ELBOW, Vec3::Z)),
        ("WRIST", wrist_proxies(template)),
        (
            "NECK",
            find_proxy(template, cubes::NECK, Vec3::Z).map(|p| p.to_vec()),
        ),
        (
            "HEAD",
            find_proxy(template, cubes::HEAD, Vec3::X).map(|p| p.to_vec()),
        ),
        ("BUST_POINT", pair(find_bust_point(template))),
        ("UNDER_BUST", pair(find_under_bust(template))),
    ]
}

/// The committed constants in the order and shape of [`derive_all`].
pub fn committed() -> Vec<(&'static str, Vec<u32>)> {
    let p = |a: [Proxy; 2]| vec![a[0][0], a[0][1], a[1][0], a[1][1]];
    vec![
        ("WAIST_BACK", vec![WAIST_BACK]),
        ("CERVICALE", vec![CERVICALE]),
        ("ACROMION", ACROMION.to_vec()),
        ("HIP", p(HIP)),
        ("KNEE", p(KNEE)),
        ("ANKLE", p(ANKLE)),
        ("SHOULDER", p(SHOULDER)),
        ("ELBOW", p(ELBOW)),
        ("WRIST", p(WRIST)),
        ("NECK", NECK.to_vec()),
        ("HEAD", HEAD.to_vec()),
        ("BUST_POINT", BUST_POINT.to_vec()),
        ("UNDER_BUST", UNDER_BUST.to_vec()),
    ]
}
