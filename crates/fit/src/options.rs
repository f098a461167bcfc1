//! The refinement's settings: one field a knob, its unit and default. How each
//! default was chosen (validation seeds, never the held-out one) is in
//! `docs/log/06-refinement.md` and `docs/log/11-refinement-sessions.md`; the method
//! they set is `docs/method.md`.

/// [`RefineOptions::wrist_sigma`]'s default (°).
pub const WRIST_SIGMA_DEG: f64 = 10.0;

/// [`RefineOptions::elbow_sigma`]'s default (°).
pub const ELBOW_SIGMA_DEG: f64 = 3.0;

/// [`RefineOptions::wrist_relinearise_rad`]'s default (°): 8 × `relinearise_rad`.
pub const WRIST_RELINEARISE_DEG: f64 = 2.0;

/// Settings of [`crate::refine()`]; [`Default`] gives `bodyshape estimate`'s.
#[derive(Clone, Debug)]
pub struct RefineOptions {
    /// Outer iterations per phase (correspondences recomputed each). Default 30.
    pub iterations: usize,
    /// Silhouette noise (px): residuals are divided by it. Default 1.
    pub sigma_px: f64,
    /// Neighbouring outline residuals are correlated: each counts 1/`correlation`.
    /// Default 4.
    pub correlation: f64,
    /// Weight of β's PCA prior. Default 2.
    pub prior_weight: f64,
    /// Residuals beyond this (px) are truncated (robust to mask outliers). Default 25.
    pub truncate_px: f64,
    /// A phase stops when an iteration lowers the energy by less than this fraction
    /// (and `patience` is spent). Default 1e-4.
    pub tolerance: f64,
    /// Weight of the joint prior on each refined joint's change from the start.
    /// Default 1.
    pub pose_prior_weight: f64,
    /// The joint prior's standard deviation (rad) of every joint but the wrists and
    /// elbows. Default 1°.
    pub pose_sigma: f64,
    /// The wrists' joint-prior σ (rad): the regressor reads hands only in part.
    /// Default [`WRIST_SIGMA_DEG`].
    pub wrist_sigma: f64,
    /// The elbows' joint-prior σ (rad): the regressor reads their bend only in part.
    /// Default [`ELBOW_SIGMA_DEG`].
    pub elbow_sigma: f64,
    /// A step turning a wrist more than this (rad; at least `relinearise_rad`)
    /// rebuilds the body. Default [`WRIST_RELINEARISE_DEG`].
    pub wrist_relinearise_rad: f64,
    /// Refine the joints' rotations (else β and the placement only). Default true.
    pub refine_pose: bool,
    /// Refine β (else it stays at the start's). Default true.
    pub refine_shape: bool,
    /// Hold the placement's height (the placement phase does). Default false.
    pub hold_height: bool,
    /// Truncation (px) of a first phase that moves only the horizontal placement and
    /// the turn; 0: no such phase. Default 100.
    pub placement_truncate_px: f64,
    /// σ (m) holding the lowest vertex on the ground y = 0; None: no ground term.
    /// Default 2 mm.
    pub ground_sigma_m: Option<f64>,
    /// σ (m) holding the root near the regressor's horizontal placement; None: no
    /// placement prior. Default 1 cm.
    pub placement_sigma_m: Option<f64>,
    /// Weight of the Canny edge term relative to the silhouette's, on views with a
    /// photo (0: off). Default 1.
    pub edge_weight: f64,
    /// Model edge vertices farther than this (px) from any photo edge are left out.
    /// Default 4.
    pub edge_truncate_px: f64,
    /// Weight of the shading term, on views with a photo (0: off). Default 1.
    pub shading_weight: f64,
    /// Intensity noise of the shading term (fraction of full scale). Default 0.05.
    pub shading_sigma: f64,
    /// Most shading vertices per view (an even subsample). Default 600.
    pub shading_points: usize,
    /// Most edge vertices per view (an even subsample). Default 800.
    pub edge_points: usize,
    /// Levels of the image pyramid the silhouettes are fitted on, coarse to fine (1:
    /// full resolution only). Default 1.
    pub pyramid_levels: usize,
    /// Iterations a phase goes on after one that did not lower the energy, keeping
    /// the best state seen. Default 3.
    pub patience: usize,
    /// A step turning a joint more than this (rad) from the linearised pose rebuilds
    /// the body (K + 1 SCAPE rebuilds). Default 0.25°.
    pub relinearise_rad: f64,
    /// `patience` of the phases that start from a converged answer (the photo terms'
    /// and the facing phase). Default 1.
    pub photo_patience: usize,
    /// `relinearise_rad` of those phases. Default 1°.
    pub photo_relinearise_rad: f64,
    /// σ (px) of the prior on one outline offset δ shared by the views (> 0: the
    /// masks' outlines lie outside the body's); None: the masks are exact. Default None.
    pub outline_offset_sigma_px: Option<f64>,
    /// With `outline_offset_sigma_px`: fit the masks as exact, read δ by one
    /// Gauss–Newton step, and fit again with δ only where |δ| reaches this (px);
    /// None: δ in every phase. Default None.
    pub outline_offset_keep_from_px: Option<f64>,
    /// Outlines facing opposite ways (normals over 120° apart) do not match. Default
    /// false (the facing phase sets it).
    pub match_facing: bool,
    /// A last phase with `match_facing`, kept where the energy with every outline
    /// matched falls too. Default true.
    pub facing_phase: bool,
    /// On masks, each wrist turned ± this (rad) about each axis is proposed (0: none).
    /// Default 5°.
    pub wrist_proposal_rad: f64,
    /// How many of the wrist proposals, lowest first, are descended. Default 2.
    pub wrist_proposals_descended: usize,
    /// Each elbow bent ± this (rad) about its x axis is proposed (0: none; with
    /// photos after the silhouettes' phase). Default 5°.
    pub elbow_proposal_rad: f64,
    /// How many of the elbow proposals are descended. Default 1.
    pub elbow_proposals_descended: usize,
    /// Where the restart runs and the start turns a wrist more than this (rad), it
    /// also runs from the start with both hands in line (0: never). Default 3°.
    pub wrist_in_line_rad: f64,
    /// On masks, each hand is placed by a pattern search over its wrist's turns on the
    /// pixels its silhouettes and the masks disagree on, from steps of this (rad; 0:
    /// none). Default 4°.
    pub hand_search_rad: f64,
    /// The hand search's bound (rad) from where the fit left the wrist. Default 12°.
    pub hand_search_bound_rad: f64,
    /// The hand search's answer is kept where the views then disagree with the masks
    /// on at least this many fewer pixels. Default 10.
    pub hand_search_keep_px: usize,
    /// On masks, each limb ([`crate::proposals::LIMBS`]) one of whose joints turned more than
    /// this (rad, in units of its own σ × `pose_sigma`) from the start is set back and
    /// settled, kept where the energy falls (0: none). Default 4°.
    pub limb_reset_rad: f64,
    /// Where a fit ends with at least this many outline points over
    /// [`crate::energy::OFF_OUTLINE_PX`] off, it runs again from the reflected start and the lower
    /// energy is kept (0: never). Default 5.
    pub restart_points_off: usize,
    /// The restart's β: `β₀ − r (β̂ − β₀)` for this r. Default 0.5.
    pub restart_reflection: f64,
    /// Each rim vertex weighs the inverse of the rim projections within this (px),
    /// so the model → image term counts the outline by its length (0: one each).
    /// Default 2.
    pub rim_spacing_px: f64,
}

impl Default for RefineOptions {
    fn default() -> Self {
        Self {
            iterations: 30,
            sigma_px: 1.0,
            correlation: 4.0,
            prior_weight: 2.0,
            truncate_px: 25.0,
            tolerance: 1e-4,
            pose_prior_weight: 1.0,
            pose_sigma: 1f64.to_radians(),
            wrist_sigma: WRIST_SIGMA_DEG.to_radians(),
            elbow_sigma: ELBOW_SIGMA_DEG.to_radians(),
            wrist_relinearise_rad: WRIST_RELINEARISE_DEG.to_radians(),
            refine_pose: true,
            refine_shape: true,
            hold_height: false,
            placement_truncate_px: 100.0,
            ground_sigma_m: Some(0.002),
            placement_sigma_m: Some(0.01),
            edge_weight: 1.0,
            edge_truncate_px: 4.0,
            shading_weight: 1.0,
            shading_sigma: 0.05,
            shading_points: 600,
            edge_points: 800,
            pyramid_levels: 1,
            patience: 3,
            relinearise_rad: 0.25f64.to_radians(),
            photo_patience: 1,
            photo_relinearise_rad: 1f64.to_radians(),
            outline_offset_sigma_px: None,
            outline_offset_keep_from_px: None,
            match_facing: false,
            facing_phase: true,
            wrist_proposal_rad: 5f64.to_radians(),
            wrist_proposals_descended: 2,
            elbow_proposal_rad: 5f64.to_radians(),
            elbow_proposals_descended: 1,
            wrist_in_line_rad: 3f64.to_radians(),
            hand_search_rad: 4f64.to_radians(),
            hand_search_bound_rad: 12f64.to_radians(),
            hand_search_keep_px: 10,
            rim_spacing_px: 2.0,
            limb_reset_rad: 4f64.to_radians(),
            restart_points_off: 5,
            restart_reflection: 0.5,
        }
    }
}

/// The joint prior's standard deviation (rad) of the joint named `name`: the
/// wrists' `wrist_sigma`, the elbows' `elbow_sigma`, every other joint's `pose_sigma`.
pub fn joint_sigma(options: &RefineOptions, name: &str) -> f64 {
    if name.starts_with("wrist_") {
        options.wrist_sigma
    } else if name.starts_with("elbow_") {
        options.elbow_sigma
    } else {
        options.pose_sigma
    }
}

/// The turn (rad) of the joint named `name` in one step past which the body is
/// re-linearised: `relinearise_rad`, the wrists' at least `wrist_relinearise_rad`.
pub fn relinearise_threshold(options: &RefineOptions, name: &str) -> f64 {
    if name.starts_with("wrist_") {
        options.relinearise_rad.max(options.wrist_relinearise_rad)
    } else {
        options.relinearise_rad
    }
}
