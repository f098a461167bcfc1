//! Synthetic data for learning and evaluation: random SCAPE bodies seen by
//! calibrated cameras and rendered as the later stages see real pictures.
//!
//! Data flow: [`sample`] (seed, index → body parameters and cameras) →
//! [`raster::rasterise`] (mesh + camera → z-buffer) → [`render`] (mask, depth,
//! normals, shading, photo, edges).

pub mod folders;
pub mod noise;
pub mod raster;

/// Cameras live in `bodyshape-camera`; re-exported here for the renderer's users.
pub use bodyshape_camera as camera;
pub use bodyshape_camera::{Camera, Rig};
pub mod render;
pub mod sample;
pub mod scan;
