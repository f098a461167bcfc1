//! Regressors from image features to SCAPE parameters (Sigal, Balan & Black 2007).
//!
//! Data flows: raw features → [`feature_map`] (standardise, whitened principal
//! coordinates, random Fourier features) → [`linear`] heads solved in closed form
//! (faer Cholesky) → [`regressor`]: ridge, kernel ridge (RBF via random Fourier
//! features) and the mixture of kernel experts with a Gaussian-mixture [`gate`];
//! model files in the workspace's versioned binary container.

pub mod feature_map;
pub mod gate;
pub mod linear;
pub mod regressor;

pub use regressor::{FitOptions, LearnError, Method, Regressor};
