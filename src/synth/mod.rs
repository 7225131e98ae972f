//! Synthetic data: depth rendering of scenes for the cameras of a rig.
//!
//! - [`analytic`] ray-casts exact depth images of spheres, capsules and
//!   planes: the oracle for back-projection tests and the tiny fixture;
//! - [`raster`] z-buffers triangle meshes into depth images;
//! - [`sensor`] applies the rig's sensor models (noise, quantisation,
//!   dropout, flying pixels) with a seed; [`frames`] draws it anew for
//!   every frame of the simulated rig, from the tables of [`frame_tables`];
//! - [`people`] makes posed synthetic adults (ground truth posed by the
//!   163-bone rig with DQS);
//! - [`scan`] records them as sessions with the ground truth beside them;
//! - [`target`] renders the calibration ball on its stick at scripted
//!   positions and records it as a session;
//! - [`training`] draws the default body model's training population;
//!   [`evaluation`] the accuracy benchmark's, which lies outside the model's
//!   span by construction.

pub mod analytic;
pub mod evaluation;
pub mod fixtures;
pub mod frame_tables;
pub mod frames;
pub mod people;
pub mod raster;
pub mod scan;
pub mod sensor;
pub mod target;
pub mod training;
