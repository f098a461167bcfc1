//! Regressors from image features to SCAPE parameters (Sigal, Balan & Black 2007).
//!
//! - [`ridge::Ridge`]: multi-output ridge regression in closed form on standardised
//!   features, λ chosen on a validation split — the baseline;
//! - model files in the workspace's versioned binary container.

pub mod ridge;

pub use ridge::Ridge;
