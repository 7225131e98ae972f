//! Anatomical landmarks for registration: a few dozen template vertices at
//! points an operator can find on any body (finger tips and middle joints,
//! wrists, elbows, shoulders, knees, ankles, heels, toe tips, head top,
//! nose, ears, navel, crotch…), and their landmark pairs (template vertex ↔
//! target point) for [`super::LarapSolver::register`] and the
//! `NAME.landmarks.json` files of [`super::batch`].
//!
//! In a real booth the target points come from markers stuck on the skin or
//! from an operator's clicks on the scan. For synthetic scans, whose ground
//! truth shares the template's topology, [`pairs_on_scan`] emulates the
//! click: the scan point nearest to the truth's landmark vertex (so the pair
//! carries the scan's noise and sampling, not the truth vertex itself).
//!
//! The vertices are found once on the unshaped template by the rules of
//! [`anatomical_landmarks`] (joint cubes of `base.obj`, extremes of the
//! skin) plus the measurement landmarks of [`crate::measure::landmarks`].
//! Indices are body indices (0..13379). Frame: the template's (m, +Y up,
//! facing +Z; the body's right is −X).
use super::LarapError;
use crate::body::template::Template;
use crate::geom::{KdTree, PointCloud};
use crate::measure::girth::{CROTCH_VERTEX, OMPHALION_VERTEX};
use crate::measure::landmarks as ml;
use glam::Vec3;

/// One anatomical landmark of the template.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AnatomicalLandmark {
    /// What it is (`r-finger-2-tip`, `l-heel`, `knee-r-front`…).
    pub name: String,
    /// Body vertex index of the template.
    pub vertex: u32,
}

/// Centre of a `base.obj` joint cube (m, template frame).
fn cube(template: &Template, name: &str) -> Result<Vec3, LarapError> {
    ml::cube_centre(template, name)
        .ok_or_else(|| LarapError::Template(format!("joint cube `{name}` missing in base.obj")))
}

/// The vertex farthest along `dir` from `origin` among those within
/// `radius` (m) of the ray and ahead of the origin.
fn farthest_along(body: &[Vec3], origin: Vec3, dir: Vec3, radius: f32) -> Option<u32> {
    let d = dir.normalize_or_zero();
    body.iter()
        .enumerate()
        .filter_map(|(i, &p)| {
            let t = (p - origin).dot(d);
            let perp = (p - origin - d * t).length();
            (t > 0.0 && perp < radius).then_some((t, i as u32))
        })
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|h| h.1)
}

/// The vertex nearest to `q`.
fn nearest(body: &[Vec3], q: Vec3) -> Option<u32> {
    body.iter()
        .enumerate()
        .min_by(|a, b| a.1.distance_squared(q).total_cmp(&b.1.distance_squared(q)))
        .map(|(i, _)| i as u32)
}

/// The vertex minimising `key` among those passing `keep`.
fn arg_min(body: &[Vec3], keep: impl Fn(Vec3) -> bool, key: impl Fn(Vec3) -> f32) -> Option<u32> {
    body.iter()
        .enumerate()
        .filter(|(_, p)| keep(**p))
        .min_by(|a, b| key(*a.1).total_cmp(&key(*b.1)))
        .map(|(i, _)| i as u32)
}

/// The landmarks of the template, found by these rules on its unshaped
/// skin (per side `r`, `l`; cubes are `base.obj`'s `joint-*` groups):
///
/// - finger tips (K = 1 thumb … 5): the skin vertex farthest along
///   `finger-K-3 → finger-K-4` within 1 cm of that ray;
/// - finger middle joints: the skin vertex nearest the `finger-K-2` cube
///   (`finger-1-3` for the thumb);
/// - toe tips (big, middle, little): farthest along `toe-1-2 → toe-1-3`,
///   `toe-3-3 → toe-3-4`, `toe-5-3 → toe-5-4` within 1 cm;
/// - heel: the most posterior (smallest z) skin vertex below the ankle cube
///   and within 3 cm of it in x;
/// - ear: the most lateral skin vertex between 4 cm below and 1 cm above
///   the eye cube, within 5 cm of the `joint-head` cube in z;
/// - head top (largest y), nose tip (largest z more than 10 cm above the
///   `joint-neck` cube);
/// - the measurement landmarks: cervicale, acromia, the two vertices of
///   the hip, knee, ankle, shoulder, elbow, wrist, neck and head proxies,
///   bust points, omphalion, crotch.
///
/// A vertex found by two rules is kept once. Errors when a cube is missing
/// or a rule finds no vertex (other assets).
pub fn anatomical_landmarks(template: &Template) -> Result<Vec<AnatomicalLandmark>, LarapError> {
    let body = template.base_body_mesh().positions;
    let mut out: Vec<AnatomicalLandmark> = Vec::new();
    let mut push = |name: String, v: Option<u32>| -> Result<(), LarapError> {
        let vertex = v.ok_or_else(|| {
            LarapError::Template(format!(
                "landmark `{name}`: no skin vertex found by its rule"
            ))
        })?;
        // A vertex found by two rules (a proxy vertex that is also a
        // measurement landmark) is kept once, under its first name.
        if !out.iter().any(|l| l.vertex == vertex) {
            out.push(AnatomicalLandmark { name, vertex });
        }
        Ok(())
    };
    for side in ["r", "l"] {
        for k in 1..=5 {
            let c3 = cube(template, &format!("joint-{side}-finger-{k}-3"))?;
            let c4 = cube(template, &format!("joint-{side}-finger-{k}-4"))?;
            push(
                format!("{side}-finger-{k}-tip"),
                farthest_along(&body, c3, c4 - c3, 0.01),
            )?;
            let mid = if k == 1 { 3 } else { 2 };
            let cm = cube(template, &format!("joint-{side}-finger-{k}-{mid}"))?;
            push(format!("{side}-finger-{k}-middle"), nearest(&body, cm))?;
        }
        for (k, a, b) in [(1, 2, 3), (3, 3, 4), (5, 3, 4)] {
            let ca = cube(template, &format!("joint-{side}-toe-{k}-{a}"))?;
            let cb = cube(template, &format!("joint-{side}-toe-{k}-{b}"))?;
            push(
                format!("{side}-toe-{k}-tip"),
                farthest_along(&body, ca, cb - ca, 0.01),
            )?;
        }
        let ankle = cube(template, &format!("joint-{side}-ankle"))?;
        push(
            format!("{side}-heel"),
            arg_min(
                &body,
                |p| p.y < ankle.y && (p.x - ankle.x).abs() < 0.03,
                |p| p.z,
            ),
        )?;
        let eye = cube(template, &format!("joint-{side}-eye"))?;
        let head = cube(template, "joint-head")?;
        let sign = if side == "r" { 1.0 } else { -1.0 };
        push(
            format!("{side}-ear"),
            arg_min(
                &body,
                |p| p.y > eye.y - 0.04 && p.y < eye.y + 0.01 && (p.z - head.z).abs() < 0.05,
                |p| sign * p.x,
            ),
        )?;
    }
    push("head-top".into(), arg_min(&body, |_| true, |p| -p.y))?;
    let neck = cube(template, "joint-neck")?;
    push(
        "nose-tip".into(),
        arg_min(&body, |p| p.y > neck.y + 0.10, |p| -p.z),
    )?;
    for (name, vertices) in ml::committed() {
        if name == "WAIST_BACK" || name == "UNDER_BUST" {
            continue;
        }
        for (k, v) in vertices.into_iter().enumerate() {
            push(format!("{}-{k}", name.to_lowercase()), Some(v))?;
        }
    }
    push("omphalion".into(), Some(OMPHALION_VERTEX))?;
    push("crotch".into(), Some(CROTCH_VERTEX))?;
    if let Some(bad) = out.iter().find(|l| l.vertex as usize >= body.len()) {
        return Err(LarapError::Template(format!(
            "landmark `{}`: vertex {} beyond the {} skin vertices",
            bad.name,
            bad.vertex,
            body.len()
        )));
    }
    Ok(out)
}

/// Emulated landmark pairs on a synthetic scan: for each landmark, the scan
/// point nearest to the ground truth's position of its vertex (`truth` has
/// the template's topology, same frame as `scan`, m) — what an operator's
/// click on the scan at that anatomical point gives. Landmarks whose vertex
/// is not in `truth`, and all of them when the scan is empty, are left out.
pub fn pairs_on_scan(
    landmarks: &[AnatomicalLandmark],
    truth: &[Vec3],
    scan: &PointCloud,
) -> Vec<(u32, Vec3)> {
    let tree = KdTree::build(&scan.positions);
    landmarks
        .iter()
        .filter_map(|l| {
            let q = *truth.get(l.vertex as usize)?;
            let hit = tree.nearest(q)?;
            Some((l.vertex, *scan.positions.get(hit.index)?))
        })
        .collect()
}

/// The text of a landmark file (`NAME.landmarks.json`, read by
/// [`super::batch::parse_landmarks`]): a JSON list of
/// `{"vertex": V, "point": [x, y, z]}` (m).
pub fn landmarks_json(pairs: &[(u32, Vec3)]) -> String {
    let list: Vec<serde_json::Value> = pairs
        .iter()
        .map(|(v, p)| serde_json::json!({ "vertex": v, "point": [p.x, p.y, p.z] }))
        .collect();
    serde_json::Value::Array(list).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::assets::Assets;

    #[test]
    fn rules_find_distinct_vertices_at_the_extremities() {
        let assets =
            Assets::locate().expect("MakeHuman assets missing: run `fixtures/makehuman/fetch`");
        let template = Template::load(&assets).unwrap();
        let body = template.base_body_mesh().positions;
        let lm = anatomical_landmarks(&template).unwrap();
        assert!(lm.len() >= 40 && lm.len() <= 90, "{} landmarks", lm.len());
        let at = |name: &str| body[lm.iter().find(|l| l.name == name).unwrap().vertex as usize];
        let top = body.iter().map(|p| p.y).fold(f32::MIN, f32::max);
        assert_eq!(at("head-top").y, top);
        // Right side is −X; the middle finger tip is the lowest point of the
        // hand, farther from the wrist than its middle joint.
        let wrist = cube(&template, "joint-r-hand").unwrap();
        let tip = at("r-finger-3-tip");
        let mid = at("r-finger-3-middle");
        assert!(tip.x < 0.0 && at("l-finger-3-tip").x > 0.0, "{tip}");
        assert!(
            tip.distance(wrist) > mid.distance(wrist) + 0.02,
            "{tip} {mid}"
        );
        assert!(at("r-heel").z < at("r-toe-1-tip").z - 0.15);
        assert!(at("r-heel").y < 0.2 * top && at("r-ear").y > 0.85 * top);
    }

    #[test]
    fn emulated_clicks_are_scan_points_and_round_trip_through_json() {
        let scan = PointCloud::from_positions(vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ]);
        let truth = vec![Vec3::new(0.9, 0.1, 0.0), Vec3::new(0.1, 0.8, 0.0)];
        let lm = vec![
            AnatomicalLandmark {
                name: "a".into(),
                vertex: 0,
            },
            AnatomicalLandmark {
                name: "b".into(),
                vertex: 1,
            },
            AnatomicalLandmark {
                name: "outside".into(),
                vertex: 7,
            },
        ];
        let pairs = pairs_on_scan(&lm, &truth, &scan);
        assert_eq!(pairs, vec![(0, Vec3::X), (1, Vec3::Y)]);
        let back =
            super::super::batch::parse_landmarks(&landmarks_json(&pairs), "x.json", 2).unwrap();
        assert_eq!(back, pairs);
    }
}
