//! Calibration of the rig by a target: a ball of known radius on a stick,
//! moved by the operator through the booth.
//!
//! - [`record`]: what the rig file says (the target's diameter, the last
//!   calibration: date, residuals, each camera's calibrated pose and floor).

pub mod record;
