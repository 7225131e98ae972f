//! LARAP non-rigid ICP (paper §2.1; Zollhöfer et al. 2012; ARAP of Sorkine
//! & Alexa 2007): the template is embedded in a regular proxy lattice
//! ([`lattice`]), the lattice deforms as rigidly as possible while the
//! template's vertices are pulled to closest points of the scan
//! ([`solver`] for the energy and its local/global minimisation, [`icp`] for
//! the correspondence loop and schedules).
//!
//! Frames and units: the template, the starting pose, the target cloud and
//! the result are all in one frame (the booth world, m). docs/larap.md gives
//! the math, the defaults and the measured figures.
//!
//! ```no_run
//! # fn demo(template: &scanbooth::geom::TriMesh, scan: &scanbooth::geom::PointCloud)
//! # -> Result<(), scanbooth::register::larap::LarapError> {
//! use scanbooth::register::larap::{LarapOptions, LarapSolver};
//! let mut solver = LarapSolver::new(template, LarapOptions::default())?;
//! let result = solver.register(scan, None, &[])?;
//! println!("{} iterations, {:?}", result.iterations.len(), result.termination);
//! # Ok(()) }
//! ```
use crate::error::{Classify, ErrorClass};

pub mod batch;
pub mod eval;
pub mod icp;
pub mod landmarks;
pub mod lattice;
pub mod solver;

pub use icp::{IterationReport, LarapOptions, LarapSolver, Registration, Stage, Termination};
pub use lattice::{Lattice, LatticeOptions};
pub use solver::{Constraint, LarapSystem};

/// Errors of the LARAP registration.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LarapError {
    /// An option has a value outside its domain.
    #[error("LARAP option `{field}`: expected {expected}, got {got}")]
    Option {
        /// The option's name (`lattice.cell_size_m`, `stages[2].gamma`…).
        field: &'static str,
        /// What is accepted.
        expected: &'static str,
        /// What was given.
        got: String,
    },
    /// The template mesh cannot be embedded.
    #[error("LARAP template: {0}")]
    Template(String),
    /// The target cloud, the starting pose or a landmark is unusable.
    #[error("LARAP input `{field}`: {problem}")]
    Input {
        /// `target.normals`, `init`, `landmarks[3].vertex`…
        field: String,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// The sparse solve failed.
    #[error("LARAP solve: {0}")]
    Solve(String),
}

impl Classify for LarapError {
    fn class(&self) -> ErrorClass {
        match self {
            LarapError::Option { .. } | LarapError::Template(_) | LarapError::Input { .. } => {
                ErrorClass::BadInput
            }
            LarapError::Solve(_) => ErrorClass::Runtime,
        }
    }
}
