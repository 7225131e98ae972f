//! The options of [`super::condition`]: the unit of a cloud's coordinates,
//! its up axis and where its floor is (`scanbooth fit --units/--up/--floor`).

use glam::DVec3;
use serde::Serialize;

/// The length unit of a cloud's coordinates (`--units`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Units {
    /// Metres (the booth's unit).
    #[default]
    M,
    /// Centimetres.
    Cm,
    /// Millimetres.
    Mm,
}

impl Units {
    /// Metres per unit.
    pub fn metres(self) -> f64 {
        match self {
            Units::M => 1.0,
            Units::Cm => 0.01,
            Units::Mm => 0.001,
        }
    }

    /// The option's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Units::M => "m",
            Units::Cm => "cm",
            Units::Mm => "mm",
        }
    }
}

/// Which axis of the cloud points up (`--up`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Up {
    /// +Y (the booth's convention).
    #[default]
    Y,
    /// −Y.
    NegY,
    /// +X.
    X,
    /// −X.
    NegX,
    /// +Z.
    Z,
    /// −Z.
    NegZ,
    /// The body's long axis, head end up (module docs).
    Auto,
}

impl Up {
    /// The option's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Up::Y => "y",
            Up::NegY => "-y",
            Up::X => "x",
            Up::NegX => "-x",
            Up::Z => "z",
            Up::NegZ => "-z",
            Up::Auto => "auto",
        }
    }

    pub(super) fn axis(self) -> Option<DVec3> {
        Some(match self {
            Up::Y => DVec3::Y,
            Up::NegY => DVec3::NEG_Y,
            Up::X => DVec3::X,
            Up::NegX => DVec3::NEG_X,
            Up::Z => DVec3::Z,
            Up::NegZ => DVec3::NEG_Z,
            Up::Auto => return None,
        })
    }

    /// The coordinate axis nearest to `dir`.
    pub(super) fn nearest(dir: DVec3) -> Up {
        let a = dir.abs();
        if a.y >= a.x && a.y >= a.z {
            if dir.y >= 0.0 { Up::Y } else { Up::NegY }
        } else if a.x >= a.z {
            if dir.x >= 0.0 { Up::X } else { Up::NegX }
        } else if dir.z >= 0.0 {
            Up::Z
        } else {
            Up::NegZ
        }
    }
}

/// Where the floor is (`--floor`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FloorAt {
    /// At y = 0 (the booth's convention).
    #[default]
    Zero,
    /// Under the soles: the cloud is shifted so that its 0.5th percentile
    /// of y is 0.
    Auto,
}

impl std::str::FromStr for Units {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [Units::M, Units::Cm, Units::Mm]
            .into_iter()
            .find(|u| u.name() == s)
            .ok_or_else(|| format!("`{s}`: expected m, cm or mm"))
    }
}

impl std::str::FromStr for Up {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.to_ascii_lowercase();
        let s = s.strip_prefix('+').unwrap_or(&s);
        [Up::Y, Up::NegY, Up::X, Up::NegX, Up::Z, Up::NegZ, Up::Auto]
            .into_iter()
            .find(|u| u.name() == s)
            .ok_or_else(|| format!("`{s}`: expected y, -y, x, -x, z, -z or auto"))
    }
}

impl std::str::FromStr for FloorAt {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "0" | "zero" => Ok(FloorAt::Zero),
            "auto" => Ok(FloorAt::Auto),
            _ => Err(format!("`{s}`: expected 0 (the floor at y = 0) or auto")),
        }
    }
}

/// What [`super::condition`] applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct IntakeOptions {
    /// The coordinates' unit.
    pub units: Units,
    /// The up axis.
    pub up: Up,
    /// The floor.
    pub floor: FloorAt,
}
