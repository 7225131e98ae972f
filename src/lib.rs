//! # scanbooth
//!
//! The software of an RGB-D body-scanning booth: six depth cameras capture a
//! customer, the raw frames are persisted before anything else, the views are
//! merged into one point cloud, and a pose-invariant statistical body model
//! (Colaianni et al. 2014) is fitted to it.
//!
//! This crate is the library; the `scanbooth` binary (`src/main.rs`,
//! `src/cli/`) only parses arguments, calls into it and prints.
//!
//! Conventions (DESIGN.md §3):
//! - units are metres everywhere in the library; reports convert to millimetres;
//! - the world frame is the booth floor, origin at the booth centre, +Y up,
//!   right-handed; camera frames follow OpenCV (x right, y down, z forward);
//! - every module has its own error type, and every error that comes from
//!   outside data names the file, the field and what was expected;
//! - library code never panics on input.
//!
//! ```
//! use scanbooth::geom::{PointCloud, KdTree};
//! use glam::Vec3;
//!
//! let cloud = PointCloud::from_positions(vec![Vec3::ZERO, Vec3::X, Vec3::Y]);
//! let tree = KdTree::build(&cloud.positions);
//! let hit = tree.nearest(Vec3::new(0.9, 0.1, 0.0)).unwrap();
//! assert_eq!(hit.index, 1);
//! ```
#![forbid(unsafe_code)]
#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used))]

pub mod acquire;
pub mod body;
pub mod calib;
pub mod depth;
pub mod error;
pub mod eval;
pub mod fit;
pub mod geom;
pub mod health;
pub mod inspect;
pub mod intake;
pub mod io;
pub mod measure;
pub mod model;
pub mod pipeline;
pub mod quality;
pub mod register;
pub mod render;
pub mod replay;
pub mod report;
pub mod synth;

pub use error::ErrorClass;
