//! A cloud from elsewhere made ready for the fit: its units, frame and
//! normals checked, each problem with its own message naming the fix, and
//! the fixes the caller asks for applied (`scanbooth fit --units/--up/--floor`;
//! `scanbooth info` reports the same problems).
//!
//! The fit expects the booth world: metres, +Y up, the floor at y = 0, one
//! outward unit normal per point (docs/replay.md "Clouds from elsewhere").
//! What is looked at, on the points' robust extent (0.5th-99.5th
//! percentiles, so a few stray points do not count):
//! - **the long axis**: the principal axis of the points (largest variance).
//!   A standing person is 3-6× taller than wide, so it is the body's height
//!   direction. Its sign (which end is the head) is the majority of three
//!   cues of the body's build (`head_votes`): the head is narrower than the
//!   feet, most of the surface lies above mid-height, and the arms beside
//!   the chest reach further across than the knees;
//! - **units**: the extent along the long axis, the body's height, must be
//!   0.5-2.6 m; 500-2,600 is millimetres, 50-260 centimetres;
//! - **the frame**: the long axis within [`MAX_TILT_DEG`] of +Y (along −Y:
//!   upside down; along X or Z: lying along another axis; in between:
//!   tilted), and the soles (the 0.5th percentile of y) within
//!   [`MAX_FLOOR_OFFSET_M`] of y = 0;
//! - **normals**: present, and pointing outward (module [`normals`]).
//!
//! Conditioning ([`condition`]) applies, in this order: the unit scale, the
//! rotation that brings the chosen up axis to +Y (the smallest such
//! rotation, so the facing is kept), the shift that puts the soles on y = 0,
//! and normals estimated or flipped outward; then the checks run again and
//! any frame problem left is an error.

pub mod normals;
mod options;

pub use options::{FloorAt, IntakeOptions, Units, Up};

use glam::{DMat3, DVec3, Vec3};
use serde::Serialize;

use crate::error::{Classify, ErrorClass};
use crate::geom::{PointCloud, RigidTransform};

/// Largest angle between the long axis and +Y of a booth-frame cloud (°).
pub const MAX_TILT_DEG: f64 = 5.0;
/// Largest distance of the soles from y = 0 in a booth-frame cloud (m).
pub const MAX_FLOOR_OFFSET_M: f64 = 0.10;
/// Plausible body heights in metres.
const HEIGHT_M: (f64, f64) = (0.5, 2.6);

/// One problem of a cloud as a booth scan, with the fix.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "problem", rename_all = "snake_case")]
pub enum CloudProblem {
    /// Too few points to judge.
    TooFewPoints {
        /// Points.
        points: usize,
    },
    /// The height is a person's in another unit.
    Units {
        /// The extent along the long axis, in the cloud's numbers.
        height: f64,
        /// The unit that makes it a person's height.
        likely: Units,
    },
    /// The height is no person's in any unit.
    Size {
        /// The extent along the long axis, in the cloud's numbers.
        height: f64,
    },
    /// The long axis is along another coordinate axis or upside down.
    Axis {
        /// The axis the head points along.
        up: Up,
    },
    /// The long axis leans from +Y.
    Tilted {
        /// Angle to +Y (°).
        degrees: f64,
    },
    /// The soles are not on y = 0.
    Floor {
        /// The soles' height (the 0.5th percentile of y, m).
        soles_m: f64,
    },
    /// No normals.
    NoNormals,
    /// Most normals point inward.
    InwardNormals {
        /// Share of normals that point outward.
        outward: f64,
    },
}

impl CloudProblem {
    /// The problem and its fix, in the user's words.
    pub fn message(&self) -> String {
        const FRAME: &str = "not in the booth frame (+Y up, floor at y = 0)";
        match *self {
            CloudProblem::TooFewPoints { points } => {
                format!("only {points} points: too few for a body (expected thousands)")
            }
            CloudProblem::Units { height, likely } => format!(
                "the body is {height:.0} units tall: looks like {}: pass `--units {}`",
                match likely {
                    Units::Mm => "millimetres",
                    Units::Cm => "centimetres",
                    Units::M => "metres",
                },
                likely.name()
            ),
            CloudProblem::Size { height } => format!(
                "the cloud's longest extent is {height:.3} units: no standing person in metres, centimetres or millimetres"
            ),
            CloudProblem::Axis { up: Up::NegY } => format!(
                "the body stands upside down (head towards −Y): {FRAME} — pass `--up -y`"
            ),
            CloudProblem::Axis { up } => format!(
                "the body lies along {} (head towards {}), {FRAME} — pass `--up {}`",
                up.name().trim_start_matches('-').to_uppercase(),
                up.name().to_uppercase(),
                up.name()
            ),
            CloudProblem::Tilted { degrees } => format!(
                "the body leans {degrees:.0}° from +Y: {FRAME} — pass `--up auto` (and `--floor auto`)"
            ),
            CloudProblem::Floor { soles_m } => format!(
                "no floor near y = 0 (the soles are at y = {soles_m:.2} m): {FRAME} — pass `--floor auto`"
            ),
            CloudProblem::NoNormals => {
                "the cloud has no normals: the fit estimates them from the neighbours and orients them outward".into()
            }
            CloudProblem::InwardNormals { outward } => format!(
                "the normals point inward ({:.0} % outward): the fit flips them",
                100.0 * outward
            ),
        }
    }

    /// Whether [`condition`] fixes it by itself (normals); the others need
    /// an option.
    pub fn fixed_by_itself(&self) -> bool {
        matches!(
            self,
            CloudProblem::NoNormals | CloudProblem::InwardNormals { .. }
        )
    }
}

/// A cloud that cannot be made a booth scan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", problems.iter().map(CloudProblem::message).collect::<Vec<_>>().join("; "))]
pub struct IntakeError {
    /// What is wrong (with the fix).
    pub problems: Vec<CloudProblem>,
}

impl Classify for IntakeError {
    fn class(&self) -> ErrorClass {
        ErrorClass::BadInput
    }
}

/// The body's long axis and extent.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Axis {
    /// Unit direction, head end.
    up: DVec3,
    /// Robust extent along it (the cloud's numbers).
    height: f64,
}

/// Fewest points judged.
const MIN_POINTS: usize = 100;

/// The problems of `cloud` as a booth scan (module docs), in the order
/// [`condition`] fixes them.
pub fn check_cloud(cloud: &PointCloud) -> Vec<CloudProblem> {
    let mut problems = frame_problems(&cloud.positions);
    if cloud.len() >= MIN_POINTS {
        match &cloud.normals {
            None => problems.push(CloudProblem::NoNormals),
            Some(n) => {
                let outward = normals::outward_share(&cloud.positions, n);
                if outward < normals::INWARD_BELOW {
                    problems.push(CloudProblem::InwardNormals { outward });
                }
            }
        }
    }
    problems
}

fn frame_problems(points: &[Vec3]) -> Vec<CloudProblem> {
    let Some(axis) = long_axis(points) else {
        return vec![CloudProblem::TooFewPoints {
            points: points.len(),
        }];
    };
    let mut problems = Vec::new();
    let h = axis.height;
    let scaled = |s: f64| h * s >= HEIGHT_M.0 && h * s <= HEIGHT_M.1;
    if !scaled(1.0) {
        problems.push(if scaled(Units::Mm.metres()) {
            CloudProblem::Units {
                height: h,
                likely: Units::Mm,
            }
        } else if scaled(Units::Cm.metres()) {
            CloudProblem::Units {
                height: h,
                likely: Units::Cm,
            }
        } else {
            CloudProblem::Size { height: h }
        });
    }
    let degrees = axis.up.angle_between(DVec3::Y).to_degrees();
    let nearest = Up::nearest(axis.up);
    if nearest != Up::Y {
        problems.push(CloudProblem::Axis { up: nearest });
        return problems;
    }
    if degrees > MAX_TILT_DEG {
        problems.push(CloudProblem::Tilted { degrees });
    }
    let soles = percentile(points.iter().map(|p| f64::from(p.y)).collect(), 0.005);
    // Judged in metres: a cloud in millimetres has its own problem above.
    let soles_m = soles * if scaled(1.0) { 1.0 } else { unit_guess(h) };
    if soles_m.abs() > MAX_FLOOR_OFFSET_M {
        problems.push(CloudProblem::Floor { soles_m });
    }
    problems
}

fn unit_guess(h: f64) -> f64 {
    [Units::Mm, Units::Cm]
        .into_iter()
        .map(Units::metres)
        .find(|s| h * s >= HEIGHT_M.0 && h * s <= HEIGHT_M.1)
        .unwrap_or(1.0)
}

/// Makes `cloud` a booth scan (module docs): the fixes of `options`, then
/// normals. Returns the cloud and the problems it had that were fixed (by
/// an option or by themselves); errors with the problems left.
pub fn condition(
    mut cloud: PointCloud,
    options: &IntakeOptions,
) -> Result<(PointCloud, Vec<CloudProblem>), IntakeError> {
    let before = check_cloud(&cloud);
    let scale = options.units.metres();
    if scale != 1.0 {
        for p in &mut cloud.positions {
            *p = (p.as_dvec3() * scale).as_vec3();
        }
    }
    let up = match options.up.axis() {
        Some(a) => Some(a),
        None => long_axis(&cloud.positions).map(|a| a.up),
    };
    if let Some(up) = up.filter(|u| u.angle_between(DVec3::Y) > 1e-9) {
        let rotation = rotation_between(up, DVec3::Y);
        cloud.transform(&RigidTransform::new(rotation, DVec3::ZERO));
    }
    if options.floor == FloorAt::Auto && !cloud.positions.is_empty() {
        let soles = percentile(
            cloud.positions.iter().map(|p| f64::from(p.y)).collect(),
            0.005,
        );
        let shift = Vec3::new(0.0, -soles as f32, 0.0);
        for p in &mut cloud.positions {
            *p += shift;
        }
    }
    let left = frame_problems(&cloud.positions);
    if !left.is_empty() {
        return Err(IntakeError { problems: left });
    }
    // Scaling, turning and shifting keep the normals' sense: the first
    // check's verdict on them stands.
    if before.contains(&CloudProblem::NoNormals) || cloud.normals.is_none() {
        cloud.normals = Some(normals::estimate_outward(&cloud.positions));
    } else if before
        .iter()
        .any(|p| matches!(p, CloudProblem::InwardNormals { .. }))
    {
        cloud.normals = cloud.normals.map(|n| n.iter().map(|v| -*v).collect());
    }
    let fixed = before
        .into_iter()
        .filter(|p| !matches!(p, CloudProblem::TooFewPoints { .. }))
        .collect();
    Ok((cloud, fixed))
}

/// The rotation taking unit `from` to unit `to` by the smallest angle; for
/// opposite directions, half a turn about X when they are ±Y (a camera's
/// frame, x right and y down, becomes x right and y up: a customer who faced
/// the camera still faces the same way), else about an axis perpendicular to
/// both.
fn rotation_between(from: DVec3, to: DVec3) -> DMat3 {
    let axis = from.cross(to);
    if axis.length() < 1e-9 {
        if from.dot(to) > 0.0 {
            return DMat3::IDENTITY;
        }
        let half_turn_axis = if from.x.abs() < 0.9 {
            DVec3::X.cross(from).cross(from).normalize()
        } else {
            DVec3::Y
        };
        return DMat3::from_axis_angle(half_turn_axis, std::f64::consts::PI);
    }
    DMat3::from_axis_angle(axis.normalize(), from.angle_between(to))
}

/// The `q` quantile of `values` (non-empty).
fn percentile(mut values: Vec<f64>, q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let i = ((values.len() - 1) as f64 * q).round() as usize;
    let (_, v, _) = values.select_nth_unstable_by(i, f64::total_cmp);
    *v
}

/// The principal axis of the finite points, signed head end up (module
/// docs), with the robust extent along it. `None` for fewer than
/// [`MIN_POINTS`] finite points.
fn long_axis(points: &[Vec3]) -> Option<Axis> {
    let pts: Vec<DVec3> = points
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| p.as_dvec3())
        .collect();
    if pts.len() < MIN_POINTS {
        return None;
    }
    let mean = pts.iter().copied().sum::<DVec3>() / pts.len() as f64;
    let mut c = [[0.0f64; 3]; 3];
    for p in &pts {
        let d = (*p - mean).to_array();
        for (i, row) in c.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v += d[i] * d[j];
            }
        }
    }
    let m = nalgebra::Matrix3::from_fn(|i, j| c[i][j]);
    let eig = m.symmetric_eigen();
    let k = (0..3).max_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))?;
    let v = eig.eigenvectors.column(k);
    let mut up = DVec3::new(v[0], v[1], v[2]).try_normalize()?;
    let t: Vec<f64> = pts.iter().map(|p| (*p - mean).dot(up)).collect();
    let lo = percentile(t.clone(), 0.005);
    let hi = percentile(t.clone(), 0.995);
    let height = hi - lo;
    if height.is_nan() || height <= 0.0 {
        return None;
    }
    if head_votes(&pts, &t, up, lo, height) < 2 {
        up = -up;
    }
    Some(Axis { up, height })
}

/// How many of the three cues say the head is at the `+up` end of the
/// points (`t` their coordinates along `up`, robust range `lo`..`lo +
/// height`): the head band (the end's 8 %) is narrower than the feet band,
/// the points' median lies above the middle (legs carry about a third of a
/// body's surface, the torso, arms and head the rest), and the chest band's
/// reach across the axis (95th percentile, 70-85 % of the height: the arms
/// beside the torso) exceeds the knees band's (15-30 %).
fn head_votes(pts: &[DVec3], t: &[f64], up: DVec3, lo: f64, height: f64) -> usize {
    let across = |from: f64, to: f64| -> Vec<f64> {
        let inside: Vec<DVec3> = pts
            .iter()
            .zip(t)
            .filter(|&(_, &s)| s >= lo + from * height && s <= lo + to * height)
            .map(|(p, &s)| *p - up * s)
            .collect();
        if inside.is_empty() {
            return Vec::new();
        }
        let centre = inside.iter().copied().sum::<DVec3>() / inside.len() as f64;
        inside.iter().map(|p| p.distance(centre)).collect()
    };
    let rms = |d: &[f64]| (d.iter().map(|x| x * x).sum::<f64>() / d.len().max(1) as f64).sqrt();
    let reach = |d: Vec<f64>| {
        if d.is_empty() {
            0.0
        } else {
            percentile(d, 0.95)
        }
    };
    let head_narrower = rms(&across(0.92, 1.0)) < rms(&across(0.0, 0.08));
    let median_high = percentile(t.to_vec(), 0.5) > lo + 0.5 * height;
    let arms_reach = reach(across(0.70, 0.85)) > reach(across(0.15, 0.30));
    usize::from(head_narrower) + usize::from(median_high) + usize::from(arms_reach)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stick person, 1.7 m, standing on y = 0 in the booth frame: legs
    /// apart, a torso, arms in an A-pose, a head; points on the surface of
    /// each part (cylinders), normals outward.
    pub(crate) fn stick_person() -> PointCloud {
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        let mut cylinder = |a: DVec3, b: DVec3, r: f64, n: usize| {
            let axis = (b - a).normalize();
            let u = axis.any_orthonormal_vector();
            let w = axis.cross(u);
            for i in 0..n {
                let s = (i as f64 + 0.5) / n as f64;
                for k in 0..24 {
                    let phi = std::f64::consts::TAU * f64::from(k) / 24.0;
                    let d = u * phi.cos() + w * phi.sin();
                    positions.push((a + (b - a) * s + d * r).as_vec3());
                    normals.push(d.as_vec3());
                }
            }
        };
        for side in [-1.0, 1.0] {
            cylinder(
                DVec3::new(0.1 * side, 0.0, 0.0),
                DVec3::new(0.1 * side, 0.85, 0.0),
                0.07,
                60,
            );
            cylinder(
                DVec3::new(0.2 * side, 1.42, 0.0),
                DVec3::new(0.55 * side, 0.9, 0.0),
                0.045,
                40,
            );
        }
        cylinder(
            DVec3::new(0.0, 0.85, 0.0),
            DVec3::new(0.0, 1.45, 0.0),
            0.16,
            50,
        );
        cylinder(
            DVec3::new(0.0, 1.5, 0.0),
            DVec3::new(0.0, 1.7, 0.0),
            0.09,
            20,
        );
        PointCloud {
            positions,
            normals: Some(normals),
            ..Default::default()
        }
    }

    fn moved(cloud: &PointCloud, t: &RigidTransform, scale: f32) -> PointCloud {
        let mut c = cloud.clone();
        c.transform(t);
        for p in &mut c.positions {
            *p *= scale;
        }
        c
    }

    #[test]
    fn a_booth_frame_person_has_no_problem_and_its_axis_is_up() {
        let cloud = stick_person();
        assert_eq!(check_cloud(&cloud), vec![]);
        let axis = long_axis(&cloud.positions).unwrap();
        assert!(axis.up.angle_between(DVec3::Y) < 0.02, "{:?}", axis.up);
        assert!((axis.height - 1.7).abs() < 0.03, "{}", axis.height);
    }

    #[test]
    fn millimetres_and_centimetres_are_named_and_fixed_by_the_option() {
        let id = RigidTransform::IDENTITY;
        for (scale, units, text) in [
            (
                1000.0,
                Units::Mm,
                "looks like millimetres: pass `--units mm`",
            ),
            (
                100.0,
                Units::Cm,
                "looks like centimetres: pass `--units cm`",
            ),
        ] {
            let cloud = moved(&stick_person(), &id, scale);
            let problems = check_cloud(&cloud);
            assert_eq!(problems.len(), 1, "{problems:?}");
            assert!(
                problems[0].message().contains(text),
                "{}",
                problems[0].message()
            );
            let err = condition(cloud.clone(), &IntakeOptions::default()).unwrap_err();
            assert!(err.to_string().contains(text), "{err}");
            let options = IntakeOptions {
                units,
                ..Default::default()
            };
            let (fixed, had) = condition(cloud, &options).unwrap();
            assert_eq!(had.len(), 1);
            let back = stick_person();
            let worst = fixed
                .positions
                .iter()
                .zip(&back.positions)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0f32, f32::max);
            assert!(worst < 1e-4, "{worst} m");
        }
    }

    #[test]
    fn every_wrong_axis_is_named_with_its_option_and_the_option_fixes_it() {
        let cases = [
            (
                DVec3::Z,
                std::f64::consts::PI,
                Up::NegY,
                "upside down (head towards −Y)",
            ),
            (
                DVec3::Z,
                -std::f64::consts::FRAC_PI_2,
                Up::X,
                "lies along X (head towards X)",
            ),
            (
                DVec3::X,
                std::f64::consts::FRAC_PI_2,
                Up::Z,
                "lies along Z (head towards Z)",
            ),
            (
                DVec3::X,
                -std::f64::consts::FRAC_PI_2,
                Up::NegZ,
                "lies along Z (head towards -Z)",
            ),
        ];
        for (axis, angle, up, text) in cases {
            let cloud = moved(
                &stick_person(),
                &RigidTransform::from_axis_angle(axis, angle, DVec3::ZERO),
                1.0,
            );
            let problems = check_cloud(&cloud);
            assert_eq!(problems, vec![CloudProblem::Axis { up }], "{text}");
            let m = problems[0].message();
            assert!(m.contains(text), "{m}");
            assert!(m.contains(&format!("pass `--up {}`", up.name())), "{m}");
            let options = IntakeOptions {
                up,
                ..Default::default()
            };
            let (fixed, _) = condition(cloud.clone(), &options).unwrap();
            assert_eq!(check_cloud(&fixed), vec![]);
            let auto = IntakeOptions {
                up: Up::Auto,
                ..Default::default()
            };
            let (fixed, _) = condition(cloud, &auto).unwrap();
            assert_eq!(check_cloud(&fixed), vec![]);
        }
    }

    #[test]
    fn a_camera_frame_cloud_is_tilted_and_off_the_floor_and_auto_fixes_both() {
        // Floor at −1.09 m, leaning 13° about X (a camera looking down).
        let t = RigidTransform::from_axis_angle(DVec3::X, 13f64.to_radians(), DVec3::ZERO).compose(
            &RigidTransform::new(DMat3::IDENTITY, DVec3::new(0.0, -1.09, 2.5)),
        );
        let cloud = moved(&stick_person(), &t, 1.0);
        let problems = check_cloud(&cloud);
        assert_eq!(problems.len(), 2, "{problems:?}");
        let CloudProblem::Tilted { degrees } = problems[0] else {
            panic!("{problems:?}");
        };
        assert!((degrees - 13.0).abs() < 1.0, "{degrees}");
        assert!(problems[0].message().contains("pass `--up auto`"));
        assert!(
            problems[1]
                .message()
                .starts_with("no floor near y = 0 (the soles are at y = "),
            "{}",
            problems[1].message()
        );
        assert!(problems[1].message().contains("pass `--floor auto`"));
        let options = IntakeOptions {
            up: Up::Auto,
            floor: FloorAt::Auto,
            ..Default::default()
        };
        let (fixed, had) = condition(cloud, &options).unwrap();
        assert_eq!(had.len(), 2);
        assert_eq!(check_cloud(&fixed), vec![]);
    }

    #[test]
    fn missing_and_inward_normals_are_fixed_by_themselves() {
        let mut cloud = stick_person();
        let truth = cloud.normals.take().unwrap();
        assert_eq!(check_cloud(&cloud), vec![CloudProblem::NoNormals]);
        let (fixed, had) = condition(cloud.clone(), &IntakeOptions::default()).unwrap();
        assert_eq!(had, vec![CloudProblem::NoNormals]);
        let n = fixed.normals.unwrap();
        let agree = n
            .iter()
            .zip(&truth)
            .filter(|(a, b)| a.dot(**b) > 0.9)
            .count();
        assert!(
            agree as f64 > 0.95 * n.len() as f64,
            "{agree} of {}",
            n.len()
        );
        cloud.normals = Some(truth.iter().map(|v| -*v).collect());
        let problems = check_cloud(&cloud);
        assert!(
            matches!(problems[..], [CloudProblem::InwardNormals { outward }] if outward < 0.1),
            "{problems:?}"
        );
        let (fixed, _) = condition(cloud, &IntakeOptions::default()).unwrap();
        assert_eq!(fixed.normals.unwrap(), truth);
    }

    #[test]
    fn a_cloud_of_no_person_size_is_refused_by_name() {
        let cloud = moved(&stick_person(), &RigidTransform::IDENTITY, 0.01);
        let err = condition(cloud, &IntakeOptions::default()).unwrap_err();
        assert!(
            err.to_string()
                .contains("no standing person in metres, centimetres or millimetres"),
            "{err}"
        );
        let few = PointCloud::from_positions(vec![Vec3::ZERO; 10]);
        assert_eq!(
            check_cloud(&few),
            vec![CloudProblem::TooFewPoints { points: 10 }]
        );
    }
}

/// The head-end cues on MakeHuman bodies of the accuracy benchmark's
/// evaluation population (both bands, booth poses with turns, steps, bent
/// elbows; needs `fixtures/makehuman/fetch`). Measured 2026-12-22: of 120
/// people, 113 get all three votes and 7 two.
#[cfg(test)]
mod population_tests {
    use super::*;
    use crate::synth::evaluation::{EvalBand, EvalGenerator};

    #[test]
    fn the_head_end_is_found_on_every_evaluation_person() {
        let assets = crate::body::assets::Assets::locate().unwrap_or_else(|e| {
            panic!("MakeHuman assets missing ({e}): run fixtures/makehuman/fetch")
        });
        let people =
            crate::synth::people::PeopleGenerator::new(&assets, Default::default()).unwrap();
        let g = EvalGenerator::new(&people);
        for band in [EvalBand::Standard, EvalBand::Extreme] {
            for i in 0..30 {
                let s = g.subject(2026, band, i).unwrap();
                let pts: Vec<DVec3> = s.mesh.positions.iter().map(|p| p.as_dvec3()).collect();
                let t: Vec<f64> = pts.iter().map(|p| p.y).collect();
                let lo = percentile(t.clone(), 0.005);
                let hi = percentile(t.clone(), 0.995);
                let votes = head_votes(&pts, &t, DVec3::Y, lo, hi - lo);
                assert!(
                    votes >= 2,
                    "{} person {i}: {votes} of 3 votes for the head end",
                    band.name()
                );
                let flipped: Vec<f64> = t.iter().map(|x| -x).collect();
                let votes = head_votes(&pts, &flipped, DVec3::NEG_Y, -hi, hi - lo);
                assert!(
                    votes <= 1,
                    "{} person {i} upside down: {votes} of 3 votes",
                    band.name()
                );
            }
        }
    }
}
