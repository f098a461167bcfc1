//! Geometry shared by every stage of bodyshape.
//!
//! - [`Mesh`]: a triangle mesh in meters, world frame (y up, body faces +z; see
//!   `CONVENTIONS.md`), counter-clockwise faces seen from outside.
//! - [`obj`] / [`ply`]: strict readers (errors name the line and the problem) and writers.
//! - [`primitives`]: a UV sphere and a box, closed and outward, for checks.
//! - [`topology`]: edge adjacency and the watertightness check that volume relies on.
//! - [`rotation`]: axis-angle, quaternions and dual quaternions (Kavan et al. 2008).
//! - [`binio`]: the little-endian, bounds-checked binary format of the model files.
//! - [`atomic`]: write-to-temporary-then-rename, so no output is ever half written.

pub mod atomic;
pub mod binio;
pub mod cloud;
pub mod glb;
pub mod mesh;
pub mod obj;
pub mod ply;
pub mod primitives;
pub mod rotation;
pub mod topology;

pub use cloud::PointCloud;
pub use mesh::{Mesh, MeshError};
pub use rotation::{DualQuat, axis_angle_to_quat, quat_to_axis_angle};
