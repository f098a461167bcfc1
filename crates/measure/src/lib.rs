//! Body measurements, each defined once in `docs/measurements.md` (ISO 8559-1 where
//! it has a definition): stature, volume, mass, girths (chest, waist, hip, neck,
//! upper arm, thigh), inseam, shoulder breadth and arm length.
//!
//! Geometry primitives mirror the definitions: [`volume`] (divergence theorem),
//! [`section_points`] (plane ∩ mesh), [`convex_hull`] and [`perimeter`] (a tape
//! measure spans concavities, so a tape girth is the convex-hull perimeter of the
//! section), and [`measure_body`] combines them at landmarks found on the mesh; a
//! mesh in another topology gets its chest, waist and hip girths from its shape
//! alone ([`shape_girths`]).

pub mod girth;
pub mod measurements;
pub mod result;
pub mod shape_girths;

pub use girth::{Plane, convex_hull, hull_area, perimeter, section_points};
pub use measurements::{
    BodyFrameError, DEFAULT_DENSITY_KG_PER_L, MeasureError, Measurements, check_standing_body, measure_body, volume,
};
