//! The full measurement set (version 2 of `docs/measurements.md`) on a body
//! mesh of the template's topology in the canonical pose: body (skin)
//! vertices only ([`landmarks::BODY_VERTEX_COUNT`]), world metres, +Y up,
//! facing +Z. No MakeHuman asset is needed: the landmarks are vertex
//! constants ([`landmarks`]).
//!
//! One-sided measurements (limb girths, arm length) are taken on the
//! body's **right** side (x < 0), as ISO 7250-1 and ANSUR do;
//! [`measure_side`] gives either side.

use super::MeasureError;
pub use super::body_mesh::BodyMesh;
use super::girth::{
    CROTCH_VERTEX, Girth, buttock_girth_of_body, torso_girth_at, waist_girth_of_body,
};
use super::landmarks;
use super::length::{polyline_length, profile_tape_length};
use super::slice::{Plane, hull_perimeter, loop_around, slice_mesh};
use crate::geom::TriMesh;
use glam::DVec3;
use serde::Serialize;
use std::io::Write;

/// Version of the definitions (`docs/measurements.md`).
pub const DEFINITIONS_VERSION: u32 = 2;

/// What a measurement is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// Vertical distance from the floor (the lowest vertex).
    Height,
    /// A length along the body.
    Length,
    /// A closed tape around a body part.
    Girth,
    /// A straight breadth.
    Width,
}

/// One measurement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measurement {
    /// Stable snake_case id (e.g. `waist_girth`).
    pub id: &'static str,
    /// English name.
    pub name: &'static str,
    /// The ISO 8559-1:2017 name, where the standard has the measurement.
    pub iso_8559_1: Option<&'static str>,
    /// What it is.
    pub kind: Kind,
    /// The value (m).
    pub value_m: f64,
    /// ISO 20685-1 maximum allowable error for this measurement (m).
    pub max_allowable_error_m: f64,
}

/// All measurements of a body.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measurements {
    /// Version of the definitions ([`DEFINITIONS_VERSION`]).
    pub definitions_version: u32,
    /// The measurements, in the order of [`DEFINITIONS`].
    pub measurements: Vec<Measurement>,
}

impl Measurements {
    /// The measurement `id`, if present.
    pub fn get(&self, id: &str) -> Option<&Measurement> {
        self.measurements.iter().find(|m| m.id == id)
    }

    /// JSON (pretty-printed; values in metres).
    pub fn to_json(&self) -> String {
        // Serialising plain structs of strings and finite numbers cannot
        // fail; a failure would still give valid (empty-object) JSON.
        serde_json::to_string_pretty(self).unwrap_or_else(|_| "{}".to_string())
    }

    /// Writes CSV: a header `id,name,iso_8559_1,kind,value_mm,max_error_mm`
    /// and one row per measurement, values in mm with 1 decimal.
    pub fn write_csv(&self, mut out: impl Write) -> std::io::Result<()> {
        writeln!(out, "id,name,iso_8559_1,kind,value_mm,max_error_mm")?;
        for m in &self.measurements {
            let kind = match m.kind {
                Kind::Height => "height",
                Kind::Length => "length",
                Kind::Girth => "girth",
                Kind::Width => "width",
            };
            writeln!(
                out,
                "{},\"{}\",\"{}\",{},{:.1},{:.1}",
                m.id,
                m.name,
                m.iso_8559_1.unwrap_or(""),
                kind,
                m.value_m * 1e3,
                m.max_allowable_error_m * 1e3
            )?;
        }
        Ok(())
    }
}

/// ISO 20685-1 maximum allowable errors (m) by class.
pub mod mae {
    /// Heights (stature, crotch height).
    pub const HEIGHT: f64 = 0.004;
    /// Segment lengths (arm length, back length).
    pub const SEGMENT_LENGTH: f64 = 0.005;
    /// Breadths (shoulder width).
    pub const BREADTH: f64 = 0.004;
    /// Large girths (chest, under-bust, waist, hip, thigh).
    pub const LARGE_GIRTH: f64 = 0.009;
    /// Small girths (neck, knee, calf, upper arm, wrist).
    pub const SMALL_GIRTH: f64 = 0.004;
}

/// A definition: id, name, ISO 8559-1 name, kind, allowable error (m).
pub type Definition = (&'static str, &'static str, Option<&'static str>, Kind, f64);

/// The measurement set in report order.
pub const DEFINITIONS: [Definition; 15] = [
    (
        "stature",
        "Stature",
        Some("body height"),
        Kind::Height,
        mae::HEIGHT,
    ),
    (
        "crotch_height",
        "Crotch height (inseam)",
        Some("inside leg length / crotch height"),
        Kind::Height,
        mae::HEIGHT,
    ),
    (
        "chest_girth",
        "Chest / bust girth",
        Some("bust girth / chest girth"),
        Kind::Girth,
        mae::LARGE_GIRTH,
    ),
    (
        "under_bust_girth",
        "Under-bust girth",
        Some("underbust girth"),
        Kind::Girth,
        mae::LARGE_GIRTH,
    ),
    (
        "waist_girth",
        "Waist girth (omphalion)",
        None,
        Kind::Girth,
        mae::LARGE_GIRTH,
    ),
    (
        "hip_girth",
        "Hip (buttock) girth",
        Some("hip girth"),
        Kind::Girth,
        mae::LARGE_GIRTH,
    ),
    (
        "neck_girth",
        "Neck girth",
        Some("neck girth"),
        Kind::Girth,
        mae::SMALL_GIRTH,
    ),
    (
        "thigh_girth",
        "Thigh girth (right)",
        Some("thigh girth"),
        Kind::Girth,
        mae::LARGE_GIRTH,
    ),
    (
        "knee_girth",
        "Knee girth (right)",
        Some("knee girth"),
        Kind::Girth,
        mae::SMALL_GIRTH,
    ),
    (
        "calf_girth",
        "Calf girth (right)",
        Some("calf girth"),
        Kind::Girth,
        mae::SMALL_GIRTH,
    ),
    (
        "upper_arm_girth",
        "Upper-arm girth (right)",
        Some("upper arm girth"),
        Kind::Girth,
        mae::SMALL_GIRTH,
    ),
    (
        "wrist_girth",
        "Wrist girth (right)",
        Some("wrist girth"),
        Kind::Girth,
        mae::SMALL_GIRTH,
    ),
    (
        "arm_length",
        "Arm length (right)",
        Some("arm length"),
        Kind::Length,
        mae::SEGMENT_LENGTH,
    ),
    (
        "shoulder_width",
        "Shoulder width (biacromial)",
        Some("shoulder width"),
        Kind::Width,
        mae::BREADTH,
    ),
    (
        "back_length",
        "Back length (cervicale to waist)",
        Some("back waist length"),
        Kind::Length,
        mae::SEGMENT_LENGTH,
    ),
];

/// The thigh girth is taken this far below the crotch vertex (m).
pub const THIGH_BELOW_CROTCH: f64 = 0.02;

/// The calf search runs over these fractions of the knee → ankle axis.
pub const CALF_SEARCH: (f64, f64) = (0.15, 0.6);

/// Step of the calf search along the axis (m).
pub const CALF_STEP: f64 = 0.002;

/// Body side of one-sided measurements.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The body's right (x < 0), landmark index 0.
    Right,
    /// The body's left (x > 0), landmark index 1.
    Left,
}

impl Side {
    fn index(self) -> usize {
        match self {
            Side::Right => 0,
            Side::Left => 1,
        }
    }
}

/// The girth of the closed loop of `plane`'s slice around `point` (its
/// convex-hull perimeter, m).
pub fn girth_around(
    mesh: &TriMesh,
    plane: &Plane,
    point: DVec3,
    what: &'static str,
) -> Result<f64, MeasureError> {
    let mut loops = slice_mesh(mesh, plane)?;
    loops.retain(|l| l.closed && l.points.len() >= 3);
    let i = loop_around(&loops, plane, point).ok_or(MeasureError::NoLoop {
        what,
        height: point.y,
    })?;
    Ok(hull_perimeter(&loops[i], plane))
}

fn axis(a: DVec3, b: DVec3, what: &'static str) -> Result<DVec3, MeasureError> {
    let d = b - a;
    if d.length() < 1e-6 {
        return Err(MeasureError::Template {
            what,
            message: "the limb axis has zero length (coincident joint proxies)".into(),
        });
    }
    Ok(d.normalize())
}

/// The one-sided measurements of `side`: (id, value m) for the thigh,
/// knee, calf, upper-arm and wrist girths and the arm length.
pub fn measure_side(mesh: &TriMesh, side: Side) -> Result<Vec<(&'static str, f64)>, MeasureError> {
    let body = BodyMesh::new(mesh, "body measurements")?;
    let s = side.index();
    let hip = body.proxy(landmarks::HIP[s], "thigh girth")?;
    let knee = body.proxy(landmarks::KNEE[s], "knee girth")?;
    let ankle = body.proxy(landmarks::ANKLE[s], "calf girth")?;
    let thigh_axis = axis(hip, knee, "thigh girth")?;
    let shank_axis = axis(knee, ankle, "calf girth")?;
    // Thigh: the axis point at THIGH_BELOW_CROTCH under the crotch.
    let crotch = body.vertex(CROTCH_VERTEX, "thigh girth")?;
    let y = crotch.y - THIGH_BELOW_CROTCH;
    let t = if thigh_axis.y.abs() > 1e-6 {
        (y - hip.y) / thigh_axis.y
    } else {
        0.0
    };
    let p = hip + thigh_axis * t;
    let thigh = girth_around(mesh, &Plane::new(p, thigh_axis)?, p, "thigh girth")?;
    let knee_n = (thigh_axis + shank_axis).normalize_or(shank_axis);
    let knee_g = girth_around(mesh, &Plane::new(knee, knee_n)?, knee, "knee girth")?;
    let len = knee.distance(ankle);
    let (f0, f1) = CALF_SEARCH;
    let steps = (((f1 - f0) * len) / CALF_STEP).ceil().max(1.0) as usize;
    let mut calf = 0.0f64;
    for k in 0..=steps {
        let f = f0 + (f1 - f0) * k as f64 / steps as f64;
        let p = knee + shank_axis * (f * len);
        calf = calf.max(girth_around(
            mesh,
            &Plane::new(p, shank_axis)?,
            p,
            "calf girth",
        )?);
    }
    let shoulder = body.proxy(landmarks::SHOULDER[s], "upper-arm girth")?;
    let elbow = body.proxy(landmarks::ELBOW[s], "upper-arm girth")?;
    let wrist = body.proxy(landmarks::WRIST[s], "wrist girth")?;
    let acromion = body.vertex(landmarks::ACROMION[s], "arm length")?;
    let olecranon = body.vertex(landmarks::ELBOW[s][1], "arm length")?;
    let wrist_low = body.vertex(landmarks::WRIST[s][1], "arm length")?;
    let upper_axis = axis(shoulder, elbow, "upper-arm girth")?;
    let mid = 0.5 * (acromion + olecranon);
    let p = shoulder + upper_axis * (mid - shoulder).dot(upper_axis);
    let upper_arm = girth_around(mesh, &Plane::new(p, upper_axis)?, p, "upper-arm girth")?;
    let fore_axis = axis(elbow, wrist, "wrist girth")?;
    let wrist_g = girth_around(mesh, &Plane::new(wrist, fore_axis)?, wrist, "wrist girth")?;
    let arm = polyline_length(&[acromion, olecranon, wrist_low]);
    Ok(vec![
        ("thigh_girth", thigh),
        ("knee_girth", knee_g),
        ("calf_girth", calf),
        ("upper_arm_girth", upper_arm),
        ("wrist_girth", wrist_g),
        ("arm_length", arm),
    ])
}

/// The back length: from the cervicale down the back midline to the
/// waist level (the omphalion's height), as a tape lies on the back
/// (bridging the lumbar hollow): [`profile_tape_length`] of the back arc of
/// the sagittal slice through the cervicale.
pub fn back_length(mesh: &TriMesh) -> Result<f64, MeasureError> {
    const WHAT: &str = "back length";
    let body = BodyMesh::new(mesh, WHAT)?;
    let c7 = body.vertex(landmarks::CERVICALE, WHAT)?;
    let navel = body.vertex(super::girth::OMPHALION_VERTEX, WHAT)?;
    let centre = super::girth::torso_centre(&body, WHAT)?;
    let plane = Plane::new(c7, DVec3::X)?;
    let inside = DVec3::new(c7.x, 0.5 * (c7.y + navel.y), centre.z);
    let mut loops = slice_mesh(mesh, &plane)?;
    loops.retain(|l| l.closed && l.points.len() >= 3);
    let i = loop_around(&loops, &plane, inside).ok_or(MeasureError::NoLoop {
        what: WHAT,
        height: inside.y,
    })?;
    let lp = &loops[i];
    let (lo, hi) = (navel.y, c7.y);
    let mut pts: Vec<DVec3> = vec![c7];
    let n = lp.points.len();
    for k in 0..n {
        let a = lp.points[k];
        let b = lp.points[(k + 1) % n];
        if a.z < centre.z && a.y > lo && a.y < hi {
            pts.push(a);
        }
        // The crossing of the waist level on the back.
        if (a.y - lo) * (b.y - lo) < 0.0 {
            let q = a + (b - a) * ((lo - a.y) / (b.y - a.y));
            if q.z < centre.z {
                pts.push(q);
            }
        }
    }
    if pts.len() < 2 {
        return Err(MeasureError::NoLoop {
            what: WHAT,
            height: lo,
        });
    }
    pts.sort_by(|a, b| b.y.total_cmp(&a.y));
    Ok(profile_tape_length(&pts, &plane, -DVec3::Z))
}

fn torso_at_vertices(
    mesh: &TriMesh,
    v: [u32; 2],
    what: &'static str,
) -> Result<Girth, MeasureError> {
    let body = BodyMesh::new(mesh, what)?;
    let y = 0.5 * (body.vertex(v[0], what)?.y + body.vertex(v[1], what)?.y);
    torso_girth_at(&body, y, what)
}

/// Every measurement of [`DEFINITIONS`] on a canonical-pose body mesh of
/// the template's topology (module docs). Errors name the measurement and
/// why (wrong vertex count, non-finite position, no loop at the landmark).
pub fn measure_body(mesh: &TriMesh) -> Result<Measurements, MeasureError> {
    let body = BodyMesh::new(mesh, "body measurements")?;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in &mesh.positions {
        lo = lo.min(f64::from(p.y));
        hi = hi.max(f64::from(p.y));
    }
    let crotch = body.vertex(CROTCH_VERTEX, "crotch height")?;
    let neck = body.proxy(landmarks::NECK, "neck girth")?;
    let head = body.proxy(landmarks::HEAD, "neck girth")?;
    let neck_axis = axis(neck, head, "neck girth")?;
    let mid_neck = 0.5 * (neck + head);
    let neck_g = girth_around(
        mesh,
        &Plane::new(mid_neck, neck_axis)?,
        mid_neck,
        "neck girth",
    )?;
    let a = [
        body.vertex(landmarks::ACROMION[0], "shoulder width")?,
        body.vertex(landmarks::ACROMION[1], "shoulder width")?,
    ];
    let mut values: Vec<(&'static str, f64)> = vec![
        ("stature", hi - lo),
        ("crotch_height", crotch.y - lo),
        (
            "chest_girth",
            torso_at_vertices(mesh, landmarks::BUST_POINT, "chest girth")?.girth,
        ),
        (
            "under_bust_girth",
            torso_at_vertices(mesh, landmarks::UNDER_BUST, "under-bust girth")?.girth,
        ),
        ("waist_girth", waist_girth_of_body(mesh)?.girth),
        ("hip_girth", buttock_girth_of_body(mesh)?.girth),
        ("neck_girth", neck_g),
        ("shoulder_width", a[0].distance(a[1])),
        ("back_length", back_length(mesh)?),
    ];
    values.extend(measure_side(mesh, Side::Right)?);
    let measurements = DEFINITIONS
        .iter()
        .filter_map(|&(id, name, iso, kind, mae)| {
            values.iter().find(|v| v.0 == id).map(|v| Measurement {
                id,
                name,
                iso_8559_1: iso,
                kind,
                value_m: v.1,
                max_allowable_error_m: mae,
            })
        })
        .collect();
    Ok(Measurements {
        definitions_version: DEFINITIONS_VERSION,
        measurements,
    })
}
