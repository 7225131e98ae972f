//! Synthetic data: depth rendering of scenes for the cameras of a rig.
//!
//! [`analytic`] ray-casts exact depth images of spheres, capsules and planes:
//! the oracle for back-projection tests and the source of the small session
//! fixtures. (The mesh rasterizer and the sensor models follow with the body
//! population.)

pub mod analytic;
