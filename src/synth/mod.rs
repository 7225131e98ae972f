//! Synthetic data: depth rendering of scenes for the cameras of a rig.
//!
//! - [`analytic`] ray-casts exact depth images of spheres, capsules and
//!   planes: the oracle for back-projection tests and the tiny fixture;
//! - [`raster`] z-buffers triangle meshes into depth images;
//! - [`sensor`] applies the rig's sensor models (noise, quantisation,
//!   dropout, flying pixels) with a seed.

pub mod analytic;
pub mod raster;
pub mod sensor;
