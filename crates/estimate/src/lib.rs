//! The pipeline a user calls: pictures of one person (masks, or photos with or
//! without background plates) and how their cameras are known in; a fitted SCAPE
//! body, its measurements (CONVENTIONS.md), their uncertainty, each view's fit and
//! typed [`Warning`]s out — or an [`EstimateError`] that says what to fix.
//!
//! Data flows one way: [`pictures`] (masks from pictures) → [`cameras`] (calibrated,
//! default, or estimated from a focal length and the height) → [`views`] (which
//! views the regressors read) → [`starts`] (the regressors' starts,
//! [`regressors`] their file) → [`fitting`] (refinement, [`tilt`] for uncalibrated
//! cameras) → [`estimator`] (measured, refused or returned) → [`output`] (the files).
//! [`dataset`] renders held-out and training bodies for `train` and `eval`.
//!
//! # Example
//!
//! Estimates the demo's person from its front and side photos and plates:
//!
//! ```
//! use bodyshape_estimate::{EstimateOptions, Estimator, demo};
//!
//! let estimator = Estimator::embedded()?;
//! let person = demo::photographed(&estimator.models().scape, 7)?;
//! let options = EstimateOptions { cameras: person.cameras.clone(), ..EstimateOptions::default() };
//! let estimate = estimator.estimate(&person.inputs, &options)?;
//! let (got, truth) = (&estimate.measurements, &person.truth);
//! assert!((got.height_m - truth.height_m).abs() < 0.01, "height {} m against {} m", got.height_m, truth.height_m);
//! assert!((got.volume_l / truth.volume_l - 1.0).abs() < 0.03, "volume {} L against {} L", got.volume_l, truth.volume_l);
//! assert!(estimate.views.iter().all(|v| v.iou > 0.95));
//! println!("{}", estimate.summary());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod backdrops;
pub mod cameras;
pub mod dataset;
pub mod demo;
pub mod estimator;
pub mod eval;
pub mod fitting;
pub mod models;
pub mod output;
pub mod people;
pub mod pictures;
pub mod regressors;
pub mod report;
pub mod semantic;
pub mod starts;
pub mod tilt;
pub mod train;
pub mod uncertainty;
pub mod views;
pub mod warning;
pub mod weight_change;

pub use cameras::{CameraSource, ViewInput};
pub use estimator::{Estimate, EstimateError, EstimateOptions, Estimator, FitSummary, FittedView};
pub use fitting::{Fitted, MaskOffset};
pub use models::Models;
pub use pictures::Picture;
pub use regressors::RegressorSet;
pub use warning::{CameraTilt, Warning};
