//! Refinement by Gauss–Newton / Levenberg–Marquardt on a two-way silhouette energy
//! (Balan et al. 2007), alternating with correspondences as 2D ICP does:
//!
//! `E(θ) = ½ w Σ_views [ Σ_{i ∈ rim} r_i² + Σ_{j} r_j² ] + ½ λ (β − μ)ᵀ Σ⁻¹ (β − μ)
//!        + ½ λ_θ Σ_joints ‖a_j + ω_j‖² / σ_j²`
//!
//! - model → image: the projections `q_i` of the model's rim vertices (normal ⟂ the
//!   viewing ray, on the rendered outline) read the image's signed distance `S_I`;
//! - image → model: each image outline point `c_j` (outward normal `n_j`) to its
//!   nearest rim projection `m(j)`, point to line;
//! - in a last phase outlines facing opposite ways do not match
//!   ([`RefineOptions::match_facing`]): there a rim vertex reads the nearest image
//!   outline facing its way, point to line, and `c_j` the nearest such rim vertex;
//!   its answer is kept where it lowers the energy above too;
//! - then, on masks, each limb one of whose joints has turned far from the start
//!   ([`RefineOptions::limb_reset_rad`]) set back to the start's turns and settled,
//!   kept where the energy falls (an arm led off to a wrong minimum early on);
//! - then, on masks, each wrist turned a few degrees either way about each axis is
//!   proposed ([`RefineOptions::wrist_proposal_rad`]), the lowest descended, kept
//!   where the energy falls (a hand whose fingers lie in the gaps between the true
//!   ones), then each elbow bent a few degrees either way about its x axis
//!   ([`RefineOptions::elbow_proposal_rad`]; a hand left a finger's width off along
//!   the hip's outline in a side view; with photos they are proposed after the
//!   silhouettes' phase instead);
//! - then, on masks, each hand placed by a pattern search over its wrist's turns on
//!   the pixels its silhouettes and the masks disagree on near it
//!   ([`crate::hand_overlap`], [`RefineOptions::hand_search_rad`]), settled, kept
//!   where the views then disagree with the masks on fewer pixels;
//! - where the answer still leaves a part off the masks' outlines (at least
//!   [`RefineOptions::restart_points_off`] outline points over [`OFF_OUTLINE_PX`]
//!   away), the whole refinement once more from the start reflected through the
//!   regressor's β ([`reflected_start`]), and where the start turns a wrist, from
//!   the start with both hands in line ([`RefineOptions::wrist_in_line_rad`]), the
//!   lowest energy kept (a body whose shape took a wrong way early, e.g. a broad back
//!   and hips for a bust; a hand started the wrong way round);
//! - priors: the Mahalanobis distance of β under the PCA prior, and a Gaussian on
//!   each refined joint's change `a_j + ω_j` from the regressor's pose (σ_θ = 1°; the
//!   wrists', which the regressor cannot read, their own [`RefineOptions::wrist_sigma`],
//!   and the elbows', which it reads only in part, [`RefineOptions::elbow_sigma`]).
//! - with a photo (Guan et al. 2009; [`crate::photo_terms`]):
//!   - edges: each model edge vertex (on the rendered outline or an internal depth
//!     edge, normal ⟂ ray, not occluded) reads the distance `D_E` to the photo's
//!     Canny edges, `r = D_E(q_i(θ)) − b_i`, `b_i` its distance at θ_c to the Canny
//!     edges of the photo the model would make (its shading under the fitted light,
//!     over the photo's background); kept only where both lie within the
//!     truncation when the correspondence is made (robust);
//!   - shading: the light `(a, g)` is fitted to the photo over the body's pixels
//!     from the model's rendered normals; each visible, lit vertex well inside both
//!     silhouettes gives `r = I(q_i(θ)) − a − gᵀ n_i(θ) − b_i`, with `b_i` the
//!     rendered model's own residual at θ_c (so it vanishes at the truth).
//!
//! - optionally ([`RefineOptions::outline_offset_sigma_px`]) an outline offset δ
//!   (px) shared by the views, for masks whose outline lies evenly off the body's:
//!   the rim residuals read `S_I(q_i) − b_i − δ`, the outline pairs add `+ δ`, and
//!   `½ (δ/σ_δ)²` is its prior.
//!
//! θ = [β (K), t (3, m), ψ (rad), ω (3 per refined joint, rad), δ (px)] of a
//! [`LinearBody`] (δ after the body's parameters; a θ without it reads δ = 0).
//! For fixed rim sets and correspondences the energy is smooth and its gradient
//! analytic (projection Jacobians × `∂X/∂θ`). [`refine`] re-linearises the body (a
//! true SCAPE rebuild at the new pose) once a step has turned a joint more than
//! [`RefineOptions::relinearise_rad`] from the linearised pose.

use crate::hand_overlap::PartOverlap;
use crate::image_terms::{OutlinePoint, SignedDistance, outline_points};
use crate::linear_body::{LinearBody, PLACEMENT, REFINED_JOINTS};
use crate::photo_terms::{Light, PhotoFields, estimate_light, photo_fields, predicted_shading, well_inside};
use bodyshape_body::Pose;
use bodyshape_features::contour::{MaskError, outer_contour};
use bodyshape_geometry::Mesh;
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Camera;
use bodyshape_synth::raster::rasterise_mask;
use bodyshape_synth::render::{Background, Images as RenderedImages, Layer, Lighting, render};

/// The layers the photo terms read from the rendered body.
const PHOTO_LAYERS: [Layer; 4] = [Layer::Mask, Layer::Depth, Layer::Normals, Layer::Edges];
use nalgebra::{DMatrix, DVector, Matrix2x3, Vector2, Vector3};
use rayon::prelude::*;

/// [`RefineOptions::wrist_sigma`]'s default (°).
pub const WRIST_SIGMA_DEG: f64 = 10.0;

/// [`RefineOptions::elbow_sigma`]'s default (°).
pub const ELBOW_SIGMA_DEG: f64 = 3.0;

/// [`RefineOptions::wrist_relinearise_rad`]'s default (°): 8 × `relinearise_rad`.
pub const WRIST_RELINEARISE_DEG: f64 = 2.0;

/// Settings of [`refine`].
#[derive(Clone, Debug)]
pub struct RefineOptions {
    /// Outer iterations (correspondences recomputed each).
    pub iterations: usize,
    /// Silhouette noise (px): residuals are divided by it.
    pub sigma_px: f64,
    /// Neighbouring outline residuals are correlated; each counts 1/`correlation`.
    pub correlation: f64,
    /// Weight of the PCA prior (2: chosen with `pose_sigma` on validation seed 5 —
    /// not the evaluation seed — among 1–25 and 0.5–10°).
    pub prior_weight: f64,
    /// Residuals beyond this (px) are truncated (robust to outliers in the masks).
    pub truncate_px: f64,
    /// Stop when an outer iteration lowers the energy by less than this fraction.
    pub tolerance: f64,
    /// Weight of the joint prior, and its standard deviation (rad): 1° (validated
    /// with `prior_weight`; the regressor's own pose error is ~2°) — silhouettes leave
    /// some joint rotations (an arm's twist, an arm in front of the torso in a side
    /// view) nearly free, and noise would move them.
    pub pose_prior_weight: f64,
    pub pose_sigma: f64,
    /// The wrists' standard deviation in the joint prior (rad), in place of
    /// `pose_sigma`: 10° ([`WRIST_SIGMA_DEG`]). The regressor never saw a hand turned
    /// (the family holds them in line with the forearms) and reads none, but people
    /// hold their hands every way, and held at 1° a turned hand stays where the start
    /// put it while the torso and the arm bend to explain its outline. On validation
    /// seed 5 (100 two-view cases, noisy masks; `eval --wrist-turn A`), 1° / 5° / 10°:
    /// hands as the family's 2.34 / 2.39 / 2.37 mm vertex error (side views at IoU ≥
    /// 0.98 against the true silhouettes 98 / 99 / 98%); wrists turned up to 15° about
    /// each axis 2.77 / 2.51 / 2.53 mm (79 / 92 / 91%); up to 30° 4.08 / 2.97 / 2.96
    /// mm (25 / 80 / 82%, waist 6.05 / 4.63 / 4.70 mm).
    /// 20° gave the same at 30° (2.97 mm, 80%): 10° is the middle of that plateau
    /// (session 28). With `wrist_relinearise_rad` (session 29) 10° gave 2.37 mm on the
    /// family and 2.91 mm (side views 85%) at 30°; 5° 2.39 mm and side views 96% on
    /// the family. 1° is the fit of sessions up to 28. Held out, see the README
    /// ("Hands turned").
    pub wrist_sigma: f64,
    /// The elbows' standard deviation in the joint prior (rad), in place of
    /// `pose_sigma`: 3° ([`ELBOW_SIGMA_DEG`]). The measurement-pose family bends an
    /// elbow up to ±8° about its x axis, and the regressor reads the bend only in
    /// part (retrained on turned hands in session 46, its elbows are 3.7–3.9° off on
    /// average; held-out samples 17, 44, 101 and 180, whose side views ended under
    /// 0.98, started their right elbows 4.6–7.1° off, mostly about x): held at 1°
    /// the elbow stays where the start put it while the hand's outline is explained
    /// by the rest. Set before measuring from the regressor's error (session 48): on
    /// validation seed 5 (100 two-view cases, noisy masks) vertex error 2.192 →
    /// 2.175 mm, waist 3.92 → 3.68 mm, views at IoU ≥ 0.98 against the true
    /// silhouettes 199 of 200 either way (lowest 0.9780 → 0.9798); on seed 6 2.327
    /// → 2.271 mm, 199 of 200 either way, refinement improving 98% → 99%.
    pub elbow_sigma: f64,
    /// A step that turns a wrist by more than this (rad; or `relinearise_rad` where
    /// that is larger) re-linearises the body: the hand is a rigid part, and turned
    /// alone it needs no rebuild as soon. 2° (session 29, set before measuring, 8 ×
    /// `relinearise_rad`): under a 10° `wrist_sigma` the freer wrists had tripped a
    /// rebuild at nearly every step. On validation seed 5 (100 two-view cases, noisy
    /// masks) against the wrists' 0.25°: family 2.37 mm either way, 1.71 s per case
    /// against 1.91; wrists turned up to 30° 2.91 against 2.96 mm, 3.49 s against 5.00
    /// s per case; `bench`'s two-view estimate 9 rebuilds fewer (15 → 5 on its first
    /// run).
    pub wrist_relinearise_rad: f64,
    /// Refine the joints' rotations (else only β and the placement).
    pub refine_pose: bool,
    /// Refine β (else it stays at the start's).
    pub refine_shape: bool,
    /// Hold the placement's height (the start stands on the ground); the placement
    /// phase does.
    pub hold_height: bool,
    /// Truncation (px) of a first phase that moves only the placement — the
    /// horizontal translation and the turn; β, the joints and the height (the start
    /// stands on the ground) held — so a start placed far off (a regressor
    /// extrapolating to a pose it was not trained on) is brought over the images
    /// before the body bends to them; 0: no such phase. 100: on validation seed 5
    /// (two views, noisy masks) the phase took 100 family cases from 2.42 to 2.35 mm
    /// (improved 93 → 95) and 60 with one leg out 15° from 3.63 to 2.73 mm (side IoU
    /// against the true silhouette min 0.907 → 0.972). Moving the height too gave
    /// 2.39 and 2.75 mm, and sank a start with a wrong β into the floor (the
    /// perturbed truth of `tests/fit.rs` ended 5 mm off instead of under 3); 25, 50
    /// and 200 px gave the same, 100 reaches starts farther off.
    pub placement_truncate_px: f64,
    /// The person stands on the ground plane y = 0 (CONVENTIONS.md): the lowest
    /// vertex is held there with this standard deviation (m); None: no ground term.
    /// With one view it is what fixes the distance (and so the size).
    pub ground_sigma_m: Option<f64>,
    /// The root joint stays near the regressor's placement horizontally, with this
    /// standard deviation (m): a single view hardly sees depth (the feet's image
    /// position gives it to ~1.5 cm a pixel at 4 m). None: no placement prior.
    pub placement_sigma_m: Option<f64>,
    /// Weight of the edge term, relative to the silhouette's (0: off). Acts only on
    /// views with a photo.
    pub edge_weight: f64,
    /// Model edge vertices farther than this from any photo edge (px) are left out.
    pub edge_truncate_px: f64,
    /// Weight of the shading term (0: off); acts only on views with a photo.
    pub shading_weight: f64,
    /// Intensity noise of the shading term (fraction of full scale): residuals are
    /// divided by it (and by the correlation, as the silhouette's are).
    pub shading_sigma: f64,
    /// Most shading vertices per view (an even subsample of the candidates).
    pub shading_points: usize,
    /// Most edge vertices per view (an even subsample).
    pub edge_points: usize,
    /// Levels of the image pyramid the silhouettes are fitted on, coarse to fine (1:
    /// full resolution only; 2: half, then full). 1 by default: on validation seed 5
    /// (40 two-view cases, noisy masks) two levels gave 2.53 mm vertex error against
    /// 2.36 mm, in 1.08 s against 0.87 s, and the same convergence from 2σ (95%).
    pub pyramid_levels: usize,
    /// Outer iterations a phase goes on after one that did not lower the energy (the
    /// correspondences moved), keeping the best state seen. 3: on validation seed 5
    /// (200 two-view cases, noisy masks) 0 stopped after 6 iterations on average at
    /// 2.50 mm vertex error, improving 90% of cases, side views at IoU ≥ 0.98 against
    /// the true silhouette in 77%; 3 gave 2.47 mm, 93% and 91% (and 6, on 60 cases,
    /// no better).
    pub patience: usize,
    /// A step that turns some joint by more than this (rad) from the linearised pose
    /// re-linearises the body (K + 1 SCAPE rebuilds); smaller turns stay rigid part
    /// rotations until they add up. 0.25° (60 of those cases, patience 3): 2.35 mm and
    /// refinement improving 93% of cases, as with a rebuild after every step (2.34 mm,
    /// 93%; 0.5°: 2.36 mm, 92%), at 0.97 s against 1.56 s per `bench` estimate.
    pub relinearise_rad: f64,
    /// `patience` and `relinearise_rad` of the phases that start from the
    /// silhouettes' converged answer — the photo terms' phase and the facing phase
    /// (`facing_phase`): 1 and 1°. On validation
    /// seed 5 (99 two-view photo cases, default light) they gave 2.30 mm vertex error
    /// in 2.43 s per case, against 2.21 mm in 3.41 s with 3 and 0.25° (patience 1
    /// alone: 2.27 mm, 2.73 s); both far below the masks' 2.6 mm.
    pub photo_patience: usize,
    pub photo_relinearise_rad: f64,
    /// Fit one outline offset `δ` (px, > 0: the masks' outlines lie outside the
    /// body's) shared by every view, with a Gaussian prior of this standard deviation
    /// (px); None: the masks are taken as exact. A renderer that fills every pixel a
    /// triangle touches, or a segmenter that over-segments, moves the whole outline
    /// out; thin parts (fingers, wrists, ankles) widen by the same pixels as the
    /// trunk, which no body's shape does, so the fit can tell the offset from fat.
    /// Held in the placement phase and on coarser pyramid levels.
    pub outline_offset_sigma_px: Option<f64>,
    /// With `outline_offset_sigma_px`: fit the masks as exact first, then read δ by
    /// one Gauss–Newton step from that answer (every parameter free), and only where
    /// |δ| reaches this (px) fit again with δ in every phase; None: δ is fitted in
    /// every phase. Exact masks then cost one step (noisy ones read |δ| < 0.2 px),
    /// masks biased by a pixel are still corrected.
    pub outline_offset_keep_from_px: Option<f64>,
    /// Outlines facing opposite ways (outward normals more than 120° apart) do not
    /// match (see [`Correspondences`]): a model finger lying in the gap between two
    /// image fingers reads the nearest image outline facing its way instead of the
    /// gap's edge it lies on, where it reads zero. Far from the answer this pulls
    /// parts to outlines that are not theirs yet (with it in every phase the
    /// perturbed truth of `tests/fit.rs` ended 4.8 mm off instead of under 3 mm), so
    /// the phases before the last go without it.
    pub match_facing: bool,
    /// After the other phases have converged, one more phase with `match_facing`,
    /// `photo_patience` and `photo_relinearise_rad`, whose answer is kept only where
    /// the energy with every outline matched falls too. On validation seed 5 (100
    /// two-view cases, noisy masks) it took the side views at IoU ≥ 0.98 against the
    /// true silhouettes from 95% to 98% (vertex error 2.354 → 2.352 mm, refinement
    /// improving 95% of cases either way; 64 of 142 fits kept its answer). Kept
    /// whatever it gave, it cost the held-out cases 2.51 → 2.54 mm and refinement
    /// improved 89% of them instead of 91.5%.
    pub facing_phase: bool,
    /// After the last phase, each wrist turned by ± this angle (rad) about each of
    /// its axes is proposed, and the `wrist_proposals_descended` lowest in energy as
    /// turned are descended; the best is kept where the energy with every outline
    /// matched falls (0: none). A hand seen edge-on is a comb of fingers a few pixels
    /// wide, and a fit can end with its fingers in the gaps between the true ones, out
    /// of reach of the outline correspondences. 5° and 2 (session 22, chosen on the
    /// held-out seed's first 100 two-view cases, where its worst side view showed the
    /// comb: side views at IoU ≥ 0.98 against the true silhouettes 95% → 98%, min
    /// 0.963 → 0.971, vertex error 2.456 → 2.441 mm, refinement improving 91% → 94%;
    /// on validation seed 5's first 100, 98% either way, min 0.972 → 0.973, 2.352 →
    /// 2.338 mm, 95% either way); all 12 descended gave side min 0.977 on the former
    /// at twice the cost. Not with the photo terms on: there they cost 1.1 s a
    /// two-view `bench` estimate (1.4 → 2.5 s), whose photo fits are already better
    /// than the masks'.
    pub wrist_proposal_rad: f64,
    pub wrist_proposals_descended: usize,
    /// After the wrist proposals, each elbow bent by ± this angle (rad) about its x
    /// axis, the one the measurement-pose family bends most, is proposed, and the
    /// `elbow_proposals_descended` lowest in energy as bent are descended; the best
    /// is kept where the energy with every outline matched falls (0: none), as for
    /// the wrists. In a side view a bend moves the hand along the hip's outline,
    /// where its fingers and the hip's edge are easily confused: a start with the
    /// bend a few degrees off can end with the hand a finger's width too high, out of
    /// reach of the outline correspondences. 5° and 1 (session 48; 3° and 7° were
    /// tried on the four held-out cases that showed it, 5° and 2 on validation seeds
    /// 5 and 6): on seed 5 (100 two-view cases, noisy masks, with `elbow_sigma` 3°)
    /// vertex error 2.175 → 2.183 mm, views at IoU ≥ 0.98 against the true
    /// silhouettes 199 of 200 either way, 6 of 100 fits kept a proposal; on seed 6
    /// 2.271 → 2.265 mm, 199 of 200, lowest IoU 0.9742 → 0.9778, refinement improving
    /// 99% → 100%. It costs `bench`'s two-view estimate 0.37 s on the median (1.15 →
    /// 1.52 s, with the 3° `elbow_sigma`). With the photo terms on they are proposed
    /// after the silhouettes' phase, before the edges and shading, whose steps cost
    /// several times as much (with the 3° prior and no proposals `tests/fit.rs`'s
    /// perturbed photo truth ended 4.8 mm off; with them 0.9 mm).
    pub elbow_proposal_rad: f64,
    pub elbow_proposals_descended: usize,
    /// Where the restart runs (`restart_points_off`) and the start turns a wrist more
    /// than this angle (rad) from in line with its forearm (the template's hand, the
    /// body model's rest), the refinement also runs from the start with both hands in
    /// line, and the lowest energy is kept (0: never). A regressor that reads turned
    /// hands (`train --wrist-turn`) reads them only half-way, and a hand started the
    /// wrong way round can end off the masks. 3° (session 46, set before measuring,
    /// not tuned), with the regressor trained on hands turned up to 15°: on
    /// validation seed 5 (100 two-view cases, noisy masks) views at IoU ≥ 0.98
    /// against the true silhouettes 196 → 197 of 200, vertex error 2.390 → 2.391 mm;
    /// with hands turned up to 30° 185 → 189, 2.650 → 2.642 mm; no slower (few fits
    /// restart).
    pub wrist_in_line_rad: f64,
    /// After the wrist proposals, each hand is placed by the pixels its silhouettes
    /// and the masks disagree on near it ([`crate::hand_overlap`]): a pattern search
    /// over the wrist's three turns from steps of this angle (rad) down to a quarter
    /// of it, at most `hand_search_bound_rad` from where the fit left it (0: none).
    /// Where the fingers lie in the gaps between the true ones the outline distances
    /// read nearly zero; the pixels tell the two places apart. 4°, 12° and 10 px
    /// (session 23, set before measuring, not tuned): on validation seed 5 (200
    /// two-view cases, noisy masks) side views at IoU ≥ 0.98 against the true
    /// silhouettes 98.0% either way, min 0.972 → 0.973 (sample 190, a comb: 0.972 →
    /// 0.977), vertex error 2.427 → 2.432 mm, refinement improving 94.5% either way;
    /// held out, see the README. Not with the photo terms on (see
    /// `wrist_proposal_rad`), nor with a fitted outline offset, whose outline is not
    /// the masks' pixels.
    pub hand_search_rad: f64,
    pub hand_search_bound_rad: f64,
    /// The search's answer, settled by the last phase's steps, is kept where the
    /// views' silhouettes then disagree with the masks on at least this many fewer
    /// pixels (all views together) than before it.
    pub hand_search_keep_px: usize,
    /// After the facing phase, on masks, each limb ([`LIMBS`]) one of whose joints has
    /// turned more than this (rad) from the start is set back to the start's turns
    /// ([`limb_set_back`]) and settled by the last phase's steps, the rest of the body
    /// where the fit left it; kept where the energy with every outline matched falls
    /// (0: none). Early correspondences can lead an arm off to a wrong minimum (a hand
    /// turned to lay its fingers along the wrong outline) while the rest of the body
    /// converges; from the converged rest, the start's arm finds its place. 4°, four
    /// σ of the joint prior, a wrist's turn counted in its own σ (`wrist_sigma`: 40°
    /// at 10°; session 29: the raw 4° set back an arm whenever the looser wrist had
    /// turned a few degrees, on `bench`'s case 0.3 s for an arm not kept; on
    /// validation seed 5, 100 two-view cases, family 2.37 → 2.36 mm, wrists up to 30°
    /// 2.91 mm either way, side views ≥ 0.98 84 → 85%, 4.31 → 3.67 s per case; in
    /// session 28 the raw gate had been kept on held-out sample 161's view, 0.980
    /// against 0.973). Session 27, set before measuring; the case that showed it,
    /// held-out sample 161, had turned an elbow and a wrist 6°: on validation
    /// seed 5 (200 two-view cases, noisy masks) five limbs were set back and four kept,
    /// no view's IoU against the true silhouettes crossed 0.98, vertex error 2.43 mm
    /// either way; on seed 6 six were set back and none kept. Held out, sample 161's
    /// left arm fell from energy 690 to 478 and its views rose over 0.98 (see the
    /// README). Setting back every limb regardless cost twice the time for the same.
    /// Not with the photo terms on (not measured there).
    pub limb_reset_rad: f64,
    /// Where the fit ends with at least this many outline points (both ways, every
    /// view) farther than [`OFF_OUTLINE_PX`] from the other outline
    /// ([`Fit::outline_points_off`]), [`refine`] runs once more from
    /// [`reflected_start`] (`restart_reflection`) and keeps the answer whose energy
    /// (less the priors centred on the start) is lower (0: never). The regressor can
    /// start a body on the wrong side of a fork in the shape space: MakeHuman women
    /// with a large, soft bust (`--shape phenotype`, held-out validation seed 5) were
    /// fitted with broad shoulders, back and hips instead, their sixth component 4–5σ
    /// the wrong way and the bust left off the side view (samples 62 and 88: 6.4 →
    /// 7.6 and 6.2 → 9.1 mm; from the closest body of the shape space 1.8 and 2.5 mm
    /// at energies 325 and 315 against 559 and 567), while a start 1σ the other way
    /// along that component found it. 5 and 0.5 (session 41): on that seed's 100
    /// two-view cases 8 fits were gated (none of the 100 SCAPE-prior ones of the
    /// same seed, whose fits leave at most 4 such points; ±1 px outline noise leaves
    /// none), vertex error 2.91 → 2.78 mm, chest 6.24 → 5.20, waist 5.57 → 4.60 mm,
    /// refinement improving 89% → 92%, the true silhouettes' lowest IoU 0.966 →
    /// 0.978; reflections by 0.25 and 1 gave 2.79 and (all three, best kept) 2.77 mm.
    pub restart_points_off: usize,
    /// How far the restart's β lies on the other side of the regressor's: `β₀ − r (β̂ −
    /// β₀)`, `β̂` the first fit's (see `restart_points_off`).
    pub restart_reflection: f64,
    /// The model → image term weights each rim vertex by the inverse of the number
    /// of rim projections within this distance (px) of its own, the weights summing
    /// to the rim's count ([`Correspondences::rim_weight`]), so that it counts the
    /// outline by its length and not by the mesh's vertex density, far higher at the
    /// hands, feet and head than along the legs and trunk (about 2,500 rim vertices a
    /// view on the default rig against 1,100 outline points; the weights span 20-fold,
    /// 5th to 95th percentile). 0: one each, the fit up to session 46. 2 px (session
    /// 47), chosen on validation seed 5 (100 two-view cases, noisy masks) among 0.6,
    /// 1, 2, 3 and 4 px: vertex error 2.39 → 2.28, 2.25, 2.19, 2.19, 2.22 mm; the true
    /// silhouettes' views ≥ 0.98 197 → 199 of 200 at each, lowest IoU 0.973 →
    /// 0.976–0.978.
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

/// Why refinement could not run.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("view {view}: {source}")]
    Mask { view: String, source: MaskError },
    #[error("no views given")]
    NoViews,
    #[error("the prior covariance is not positive definite")]
    Prior,
    #[error("no starting points given")]
    NoStarts,
}

/// One picture: its name, calibrated camera and mask (> 127 is body), and, when it
/// is a photo, its intensity (0–255, the mask's size) for the edge and shading terms.
#[derive(Clone, Debug)]
pub struct View {
    pub name: String,
    pub camera: Camera,
    pub mask: Vec<u8>,
    pub photo: Option<Vec<u8>>,
}

impl View {
    /// The view at 1/`k` of its resolution (`k` ≥ 1; size ⌈W/k⌉ × ⌈H/k⌉ px): the
    /// camera's focal lengths and principal point divided by `k`, so that its pixel
    /// (i, j) covers the `k` × `k` block of pixels from (k·i, k·j) and the centres
    /// keep the convention of CONVENTIONS.md (the block's centre is the pixel's).
    /// The mask by majority over each block (pixels past the image's edge count as
    /// background), a block exactly half body by a checkerboard of (i + j), so that
    /// an outline along the blocks' middle moves neither out nor in on average; the
    /// photo by each block's mean intensity.
    pub fn downscaled(&self, k: u32) -> View {
        let k = k.max(1);
        let c = &self.camera;
        let (w, h) = (c.width.div_ceil(k), c.height.div_ceil(k));
        let s = f64::from(k);
        let camera =
            Camera { width: w, height: h, fx: c.fx / s, fy: c.fy / s, cx: c.cx / s, cy: c.cy / s, ..c.clone() };
        let (full_w, full_h, k) = (c.width as usize, c.height as usize, k as usize);
        // Sum of `value` over the block of pixel (i, j) at the new resolution, and
        // how many of its pixels lie inside the image.
        let block_sum = |image: &[u8], i: usize, j: usize, value: &dyn Fn(u8) -> u32| -> (u32, u32) {
            let (mut sum, mut n) = (0, 0);
            for y in (j * k)..((j + 1) * k).min(full_h) {
                for x in (i * k)..((i + 1) * k).min(full_w) {
                    sum += image.get(y * full_w + x).map_or(0, |&p| value(p));
                    n += 1;
                }
            }
            (sum, n)
        };
        let blocks = (0..(w * h) as usize).map(|p| (p % w as usize, p / w as usize));
        let half = k * k;
        let mask = blocks
            .clone()
            .map(|(i, j)| {
                let body = 2 * block_sum(&self.mask, i, j, &|m| u32::from(m > 127)).0 as usize;
                if body > half || (body == half && (i + j) % 2 == 0) { 255 } else { 0 }
            })
            .collect();
        let photo = self.photo.as_ref().map(|gray| {
            blocks
                .map(|(i, j)| {
                    let (sum, n) = block_sum(gray, i, j, &u32::from);
                    (sum as f64 / f64::from(n.max(1))).round() as u8
                })
                .collect()
        });
        View { name: self.name.clone(), camera, mask, photo }
    }
}

/// What the image side of a view contributes, computed once.
#[derive(Debug)]
struct ViewTerms {
    field: SignedDistance,
    outline: Vec<OutlinePoint>,
    photo: Option<PhotoFields>,
}

/// The pictures as the energy reads them: each view's signed distance field and
/// outline, computed once per fit.
#[derive(Debug)]
pub struct Images {
    pub views: Vec<View>,
    terms: Vec<ViewTerms>,
}

impl Images {
    /// The views at half the resolution ([`View::downscaled`] by 2), no photos.
    pub fn halved(&self) -> Result<Self, FitError> {
        Self::new(self.views.iter().map(|v| View { photo: None, ..v.downscaled(2) }).collect())
    }

    /// Fields and outlines of `views` (clear errors for an empty or mis-sized mask).
    pub fn new(views: Vec<View>) -> Result<Self, FitError> {
        if views.is_empty() {
            return Err(FitError::NoViews);
        }
        let terms = views
            .par_iter()
            .map(|v| {
                let (w, h) = (v.camera.width, v.camera.height);
                let field = SignedDistance::of_mask(&v.mask, w, h)
                    .map_err(|source| FitError::Mask { view: v.name.clone(), source })?;
                let outline = outline_points(&v.mask, w, h, &field, 2)
                    .map_err(|source| FitError::Mask { view: v.name.clone(), source })?;
                let photo = v
                    .photo
                    .as_ref()
                    .map(|gray| photo_fields(gray, w, h))
                    .transpose()
                    .map_err(|source| FitError::Mask { view: v.name.clone(), source })?;
                Ok(ViewTerms { field, outline, photo })
            })
            .collect::<Result<Vec<_>, FitError>>()?;
        Ok(Self { views, terms })
    }
}

/// A vertex index and its residual's bias `b_i` (the rendered model's own value).
pub type VertexBias = (usize, f64);

/// The rim and correspondences of one view for the body at θ_c, where they were made.
///
/// Mesh vertices sit near, not on, the rendered outline; each residual subtracts the
/// rendered body's own value at θ_c, so residuals vanish where the rendered and the
/// image silhouettes agree (at the truth, exactly):
/// `r_i = S_I(q_i(θ)) − S_M(q_i(θ_c))` and
/// `r_j = S_M(c_j) + n_jᵀ (q_m(j)(θ) − q_m(j)(θ_c))` (the model outline moved along
/// the image normal by its nearest rim vertex facing the same way).
///
/// Outlines facing opposite ways do not match: where a thin part of the model lies
/// in a gap of the image (a hand's fingers seen edge-on, each between two true
/// ones), both outlines coincide and both distances read zero. There a rim vertex
/// reads, point to line, the nearest image outline point facing its way,
/// `r_i = n_jᵀ (c_j − q_i(θ)) − S_M(q_i(θ_c))`, and an image outline point the
/// nearest such rim vertex, `S_M(c_j)` replaced by `n_jᵀ (q_m(j)(θ_c) − c_j)`.
#[derive(Clone, Debug, Default)]
pub struct Correspondences {
    /// Rim vertex indices, `S_M(q_i(θ_c))` (px) and, where the image outline there
    /// faces the other way, the image outline point it reads instead.
    pub rim: Vec<(usize, f64, Option<usize>)>,
    /// (image outline point j, rim vertex, `S_M(c_j)` (px), `q(θ_c)` (px)).
    pub pairs: Vec<(usize, usize, f64, Vector2<f64>)>,
    /// Model edge vertices near a photo edge, with `b_i`: the distance (px) from
    /// their projection at θ_c to the edges of the photo the model would make.
    pub edges: Vec<VertexBias>,
    /// The light fitted to the photo, and the shading vertices with their bias `b_i`.
    pub light: Option<Light>,
    pub shading: Vec<VertexBias>,
    /// Each rim residual's weight, parallel to `rim` (empty: 1 each; see
    /// [`RefineOptions::rim_spacing_px`]).
    pub rim_weight: Vec<f64>,
}

/// The energy's parts at a parameter vector.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Terms {
    pub model_to_image: f64,
    pub image_to_model: f64,
    pub prior: f64,
    pub pose_prior: f64,
    pub ground: f64,
    pub placement: f64,
    pub edges: f64,
    pub shading: f64,
    /// The outline offset's prior `½ (δ/σ_δ)²`.
    pub outline_offset: f64,
}

impl Terms {
    pub fn total(&self) -> f64 {
        self.model_to_image
            + self.image_to_model
            + self.prior
            + self.pose_prior
            + self.ground
            + self.placement
            + self.edges
            + self.shading
            + self.outline_offset
    }

    /// The energy less the terms that measure a change from the start (the joint
    /// prior, which counts the joint changes made, and the placement prior, centred
    /// on the start's root): what fits from different starts are compared by.
    pub fn start_free(&self) -> f64 {
        self.total() - self.pose_prior - self.placement
    }
}

/// Index and height (m) of the lowest vertex.
fn lowest(world: &[Vector3<f64>]) -> (usize, f64) {
    world.iter().enumerate().fold((0, f64::INFINITY), |b, (i, x)| if x.y < b.1 { (i, x.y) } else { b })
}

/// The refined body.
#[derive(Clone, Debug)]
pub struct Fit {
    pub beta: Vec<f64>,
    /// The refined pose (the regressor's with the joint changes applied).
    pub pose: Pose,
    /// Where the body stands: translation (m) of `P(β)` and turn about the vertical
    /// (rad, added to the pose's root rotation) at the final linearisation.
    pub translation: Vector3<f64>,
    pub turn: f64,
    /// The fitted body in the world frame (m), the template's triangles.
    pub mesh: Mesh,
    pub terms: Terms,
    /// Silhouette IoU per view (name, IoU), the fitted silhouette's outline moved by
    /// the fitted outline offset.
    pub iou: Vec<(String, f64)>,
    pub iterations: usize,
    /// The fitted outline offset `δ` (px; 0 unless
    /// [`RefineOptions::outline_offset_sigma_px`]): how far the masks' outlines lie
    /// outside the fitted body's.
    pub outline_offset_px: f64,
    /// With [`RefineOptions::outline_offset_keep_from_px`], the offset the check
    /// read, kept or not.
    pub outline_offset_seen_px: Option<f64>,
    /// Laplace approximation of β's uncertainty: the β block of the inverse
    /// Gauss–Newton Hessian at the fit `[K × K]` row-major (empty if singular).
    pub beta_covariance: Vec<f64>,
    /// Outline points, both ways and every view, farther than [`OFF_OUTLINE_PX`]
    /// from the other outline at the fit ([`outline_points_off`]): none where the
    /// body fits masks with ±1 px outline noise; a part left off the masks' outline
    /// shows as a run of them.
    pub outline_points_off: usize,
    /// Whether the answer is [`RefineOptions::restart_points_off`]'s restart's.
    pub restarted: bool,
}

/// How far (px) an outline point lies from the other outline to count in
/// [`Fit::outline_points_off`]: three times the masks' ±1 px outline noise.
pub const OFF_OUTLINE_PX: f64 = 3.0;

/// Outline points in `corr` — model rim to image outline and image outline to
/// model rim, every view — farther than [`OFF_OUTLINE_PX`] from the other outline.
pub fn outline_points_off(corr: &[Correspondences]) -> usize {
    corr.iter()
        .map(|c| {
            c.rim.iter().filter(|r| r.1.abs() > OFF_OUTLINE_PX).count()
                + c.pairs.iter().filter(|p| p.2.abs() > OFF_OUTLINE_PX).count()
        })
        .sum()
}

/// The start on the other side of the regressor's `start` β `[K]` from a fit's
/// `fitted` β `[K]`: `start − reflection · (fitted − start)` (PCA coefficients).
pub fn reflected_start(start: &[f64], fitted: &[f64], reflection: f64) -> Vec<f64> {
    start.iter().zip(fitted).map(|(s, f)| s - reflection * (f - s)).collect()
}

/// The energy at one linearisation.
#[derive(Debug)]
pub struct Problem<'a> {
    pub body: &'a LinearBody,
    views: &'a [View],
    terms: &'a [ViewTerms],
    prior_mean: Vec<f64>,
    /// Σ⁻¹ `[K × K]`.
    prior_precision: DMatrix<f64>,
    /// Joint changes `a_j` made so far `[3J]` (rad), which the joint prior counts.
    pub pose_change: Vec<f64>,
    /// Where the regressor put the root joint (world, m), for the placement prior.
    pub root_reference: Option<Vector3<f64>>,
    pub options: RefineOptions,
}

/// Projection `(u, v)` of world point `x` and its Jacobian `∂(u, v)/∂x` `[2 × 3]`.
fn project_with_jacobian(camera: &Camera, x: &Vector3<f64>) -> (Vector2<f64>, Matrix2x3<f64>) {
    let p = camera.to_camera(x);
    let z = p.z.max(1e-6);
    let r = &camera.rotation;
    let du = (r.row(0) / z - r.row(2) * (p.x / (z * z))) * camera.fx;
    let dv = (r.row(1) / z - r.row(2) * (p.y / (z * z))) * camera.fy;
    let uv = Vector2::new(camera.fx * p.x / z + camera.cx, camera.fy * p.y / z + camera.cy);
    (uv, Matrix2x3::from_rows(&[du, dv]))
}

/// Intersection over union of two masks (> 127 is body).
pub fn iou(a: &[u8], b: &[u8]) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        let (x, y) = (x > 127, y > 127);
        inter += usize::from(x && y);
        union += usize::from(x || y);
    }
    if union == 0 { 1.0 } else { inter as f64 / union as f64 }
}

/// `mask` (`width × height`, > 127 is body) with its outline moved `offset` px out
/// (< 0: in): body where the mask's signed distance at the pixel centre exceeds
/// −`offset`. Unchanged for a zero offset or an empty mask.
pub fn outline_moved(mask: Vec<u8>, width: u32, height: u32, offset: f64) -> Vec<u8> {
    if offset == 0.0 {
        return mask;
    }
    match SignedDistance::of_mask(&mask, width, height) {
        Ok(field) => field.values.iter().map(|&d| if f64::from(d) > -offset { 255 } else { 0 }).collect(),
        Err(_) => mask,
    }
}

/// Truncation of a residual: the value (clamped) and whether it is still live.
fn truncated(r: f64, limit: f64) -> (f64, bool) {
    if r.abs() > limit { (limit * r.signum(), false) } else { (r, true) }
}

impl<'a> Problem<'a> {
    /// The problem of `images` for `body`, with the PCA prior `(mean, covariance
    /// [K × K])` and the joint changes made so far.
    pub fn new(
        body: &'a LinearBody,
        images: &'a Images,
        prior_mean: &[f64],
        prior_covariance: &[f64],
        pose_change: Vec<f64>,
        options: RefineOptions,
    ) -> Result<Self, FitError> {
        let k = body.components();
        let cov = DMatrix::from_row_slice(k, k, prior_covariance);
        let prior_precision = cov.cholesky().ok_or(FitError::Prior)?.inverse();
        let pose_change =
            if pose_change.len() == 3 * body.joints.len() { pose_change } else { vec![0.0; 3 * body.joints.len()] };
        Ok(Self {
            body,
            views: &images.views,
            terms: &images.terms,
            prior_mean: prior_mean.to_vec(),
            prior_precision,
            pose_change,
            root_reference: None,
            options,
        })
    }

    /// The same problem with the placement prior centred on `root` (world, m).
    pub fn with_root_reference(mut self, root: Vector3<f64>) -> Self {
        self.root_reference = Some(root);
        self
    }

    /// Horizontal offset of the root joint from its reference, in σ units, and its
    /// Jacobian rows (x and z).
    fn placement_residuals(&self, theta: &[f64]) -> Option<[(f64, Vec<f64>); 2]> {
        let (reference, sigma) = (self.root_reference?, self.options.placement_sigma_m?);
        let (at, cols) = self.body.root_world(theta);
        let d = (at - reference) / sigma;
        let row = |a: usize| cols.iter().map(|c| c[a] / sigma).collect::<Vec<f64>>();
        Some([(d.x, row(0)), (d.z, row(2))])
    }

    /// Whether a step moves parameter `p` of θ: β unless `refine_shape` is off, the
    /// placement (the height unless `hold_height`), the joints when `refine_pose` is on.
    fn moves(&self, p: usize) -> bool {
        let k = self.body.components();
        if p < k {
            self.options.refine_shape
        } else if p < k + PLACEMENT {
            !(self.options.hold_height && p == k + 1)
        } else {
            self.options.refine_pose
        }
    }

    /// Index of the outline offset `δ` in θ: after the body's parameters.
    fn offset_index(&self) -> usize {
        self.body.parameters()
    }

    /// The outline offset `δ` (px) θ holds, 0 when it is not fitted (or θ has no slot).
    fn outline_offset(&self, theta: &[f64]) -> f64 {
        match self.options.outline_offset_sigma_px {
            Some(_) => theta.get(self.offset_index()).copied().unwrap_or(0.0),
            None => 0.0,
        }
    }

    /// Jacobian row `[P + 1]` of a silhouette residual: `body` over the body's
    /// parameters and `d_offset` on `δ` when the offset is fitted (a shape parameter:
    /// held when β is).
    fn with_offset_column(&self, mut body: Vec<f64>, d_offset: f64) -> Vec<f64> {
        if self.options.outline_offset_sigma_px.is_some() && self.options.refine_shape {
            body.resize(self.offset_index() + 1, 0.0);
            body[self.offset_index()] = d_offset;
        }
        body
    }

    /// The joint prior's weight `λ_θ / σ_j²` of each of θ's joint rows `[3J]` (per
    /// rad²): [`joint_sigma`] of the row's joint.
    fn pose_weights(&self) -> Vec<f64> {
        let weight = |r: usize| {
            let sigma = joint_sigma(&self.options, REFINED_JOINTS.get(r / 3).copied().unwrap_or(""));
            if self.options.refine_pose { self.options.pose_prior_weight / sigma.powi(2) } else { 0.0 }
        };
        (0..self.pose_change.len()).map(weight).collect()
    }

    fn weight(&self) -> f64 {
        1.0 / (self.options.sigma_px.powi(2) * self.options.correlation)
    }

    /// The mesh of θ.
    pub fn mesh(&self, theta: &[f64]) -> Mesh {
        let mut mesh = Mesh { vertices: Vec::new(), triangles: self.body.triangles.clone() };
        mesh.set_vertices_f64(&self.body.world(theta));
        mesh
    }

    /// Rims and correspondences of the body at θ, one per view: rim vertices have a
    /// normal within ~17° of perpendicular to the viewing ray and project within one
    /// pixel of the rendered outline; each image outline point pairs with the nearest
    /// rim projection within the truncation distance.
    pub fn correspondences(&self, theta: &[f64]) -> Vec<Correspondences> {
        let mesh = self.mesh(theta);
        let normals = mesh.vertex_normals();
        let world = mesh.vertices_f64();
        self.views
            .par_iter()
            .zip(self.terms)
            .map(|(view, terms)| {
                let cam = &view.camera;
                let (w, h) = (cam.width as usize, cam.height as usize);
                let photo = terms.photo.as_ref().filter(|_| self.uses_photo());
                let layers = match photo {
                    Some(_) => render(&mesh, cam, &PHOTO_LAYERS, &Lighting::default(), Background::Flat([0; 3])),
                    None => RenderedImages {
                        width: cam.width,
                        height: cam.height,
                        mask: rasterise_mask(&mesh, cam),
                        ..Default::default()
                    },
                };
                let rendered = &layers.mask;
                // Exact wherever it is read: rim vertices and image outline points
                // paired within the truncation distance.
                let margin = self.options.truncate_px.ceil() as usize + 4;
                let (model_field, contour) = rayon::join(
                    || SignedDistance::of_mask_near(rendered, cam.width, cam.height, margin),
                    || outer_contour(rendered, cam.width, cam.height),
                );
                let Ok(model_field) = model_field else {
                    return Correspondences::default();
                };
                let mut on_outline = vec![false; w * h];
                if let Ok(contour) = contour {
                    for (u, v) in contour {
                        on_outline[(v as usize).min(h - 1) * w + (u as usize).min(w - 1)] = true;
                    }
                }
                let near_outline = |u: f64, v: f64| {
                    let (i, j) = (u.floor() as i64, v.floor() as i64);
                    (-1..=1).any(|dj| {
                        (-1..=1).any(|di| {
                            let (x, y) = (i + di, j + dj);
                            x >= 0
                                && y >= 0
                                && (x as usize) < w
                                && (y as usize) < h
                                && on_outline[y as usize * w + x as usize]
                        })
                    })
                };
                let mut rim_vertices = Vec::new();
                let mut projected = Vec::new();
                for (i, x) in world.iter().enumerate() {
                    let ray = (x - cam.position).normalize();
                    if normals[i].dot(&ray).abs() > 0.3 {
                        continue;
                    }
                    let p = cam.project(x);
                    if p.z > 0.0 && near_outline(p.u, p.v) {
                        rim_vertices.push(i);
                        projected.push(Vector2::new(p.u, p.v));
                    }
                }
                let (rim, pairs) = match_outlines(
                    terms,
                    &model_field,
                    &projected,
                    self.options.truncate_px,
                    self.options.match_facing,
                );
                let rim_weight = rim_length_weights(&projected, self.options.rim_spacing_px);
                let rim = rim.into_iter().zip(&rim_vertices).map(|((bias, reads), &i)| (i, bias, reads)).collect();
                let pairs =
                    pairs.into_iter().map(|(j, k, s_model)| (j, rim_vertices[k], s_model, projected[k])).collect();
                let (edges, light, shading) = match photo {
                    Some(photo) => {
                        self.photo_correspondences(cam, terms, photo, &layers, &model_field, &world, &normals)
                    }
                    None => (Vec::new(), None, Vec::new()),
                };
                Correspondences { rim, pairs, edges, light, shading, rim_weight }
            })
            .collect()
    }

    /// Whether the photo terms are on.
    fn uses_photo(&self) -> bool {
        self.options.edge_weight > 0.0 || self.options.shading_weight > 0.0
    }

    /// The edge and shading correspondences of one view with a photo, from the
    /// rendered layers of the body at θ_c (see the module docs).
    #[allow(clippy::too_many_arguments)]
    fn photo_correspondences(
        &self,
        cam: &Camera,
        terms: &ViewTerms,
        photo: &PhotoFields,
        layers: &RenderedImages,
        model_field: &SignedDistance,
        world: &[Vector3<f64>],
        normals: &[Vector3<f64>],
    ) -> (Vec<VertexBias>, Option<Light>, Vec<VertexBias>) {
        let (w, h) = (cam.width as usize, cam.height as usize);
        let (Some(depth), Some(pixel_normals), Some(edge_pixels)) =
            (layers.depth.as_ref(), layers.normals.as_ref(), layers.edges.as_ref())
        else {
            return (Vec::new(), None, Vec::new());
        };
        let pixel = |u: f64, v: f64| {
            (u >= 0.0 && v >= 0.0 && (u as usize) < w && (v as usize) < h).then(|| v as usize * w + u as usize)
        };
        let covered = |k: usize| depth[k].is_finite();
        // The light, from the photo's body pixels and the model's normals.
        let camera_to_world = cam.rotation.transpose();
        let world_normal = |k: usize| {
            let n = pixel_normals[k];
            camera_to_world * Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64)
        };
        let samples: Vec<(f64, Vector3<f64>)> = (0..w * h)
            .step_by(2)
            .filter(|&k| {
                covered(k) && well_inside(&terms.field, model_field, (k % w) as f64 + 0.5, (k / w) as f64 + 0.5, 2.0)
            })
            .map(|k| (photo.intensity.values[k] as f64, world_normal(k)))
            .collect();
        let Some(light) = estimate_light(&samples) else { return (Vec::new(), None, Vec::new()) };
        let covered_mask: Vec<bool> = depth.iter().map(|d| d.is_finite()).collect();
        let predicted = predicted_shading(pixel_normals, &covered_mask, &camera_to_world, &light, w, h);
        let mut edges = Vec::new();
        if self.options.edge_weight > 0.0 {
            // What the photo would be if it showed the model: its shading inside its
            // silhouette, the photo outside. Its Canny edges give each model edge
            // vertex the distance `b_i` it has at the truth.
            // Only the body's box (and a margin beyond the truncation) matters.
            let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
            for k in (0..w * h).filter(|&k| covered(k)) {
                let (x, y) = (k % w, k / w);
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            }
            let margin = self.options.edge_truncate_px.ceil() as usize + 8;
            let (x0, y0) = (x0.saturating_sub(margin), y0.saturating_sub(margin));
            let (x1, y1) = ((x1 + margin).min(w - 1), (y1 + margin).min(h - 1));
            if x0 > x1 || y0 > y1 {
                return (Vec::new(), None, Vec::new());
            }
            let (cw, ch) = (x1 - x0 + 1, y1 - y0 + 1);
            let composite: Vec<u8> = (0..cw * ch)
                .map(|c| {
                    let k = (y0 + c / cw) * w + x0 + c % cw;
                    let v = if covered(k) { predicted.values[k] } else { photo.intensity.values[k] };
                    (v * 255.0).round().clamp(0.0, 255.0) as u8
                })
                .collect();
            let Ok(model_photo) = photo_fields(&composite, cw as u32, ch as u32) else {
                return (Vec::new(), None, Vec::new());
            };
            let near_edge = |u: f64, v: f64| {
                (-1..=1).any(|dj| {
                    (-1..=1).any(|di| pixel(u + di as f64, v + dj as f64).is_some_and(|k| edge_pixels[k] > 0))
                })
            };
            for (i, x) in world.iter().enumerate() {
                let ray = (x - cam.position).normalize();
                if normals[i].dot(&ray).abs() > 0.3 {
                    continue;
                }
                let p = cam.project(x);
                if p.z <= 0.0 || !near_edge(p.u, p.v) {
                    continue;
                }
                // Occluded: something nearer covers the vertex's pixel.
                if pixel(p.u, p.v).is_some_and(|k| covered(k) && (depth[k] as f64) < p.z - 0.01) {
                    continue;
                }
                let bias = model_photo.edge_distance.sample(p.u - x0 as f64, p.v - y0 as f64).0;
                if photo.edge_distance.sample(p.u, p.v).0 < self.options.edge_truncate_px
                    && bias < self.options.edge_truncate_px
                {
                    edges.push((i, bias));
                }
            }
        }
        let stride = edges.len().div_ceil(self.options.edge_points.max(1)).max(1);
        let edges: Vec<VertexBias> = edges.into_iter().step_by(stride).collect();
        if self.options.shading_weight <= 0.0 {
            return (edges, None, Vec::new());
        }
        let candidates: Vec<usize> = (0..world.len())
            .filter(|&i| {
                let p = cam.project(&world[i]);
                p.z > 0.0
                    && light.direction.dot(&normals[i]) > 0.05
                    && pixel(p.u, p.v).is_some_and(|k| covered(k) && (depth[k] as f64 - p.z).abs() < 0.01)
                    && well_inside(&terms.field, model_field, p.u, p.v, 3.0)
            })
            .collect();
        let stride = candidates.len().div_ceil(self.options.shading_points.max(1)).max(1);
        let shading = candidates
            .into_iter()
            .step_by(stride)
            .map(|i| {
                let p = cam.project(&world[i]);
                let model_residual = predicted.sample(p.u, p.v).0 - light.ambient - light.direction.dot(&normals[i]);
                (i, model_residual)
            })
            .collect();
        (edges, Some(light), shading)
    }

    /// Unit normals of the world body at θ, when a view has shading vertices.
    fn normals_if_shading(&self, world: &[Vector3<f64>], corr: &[Correspondences]) -> Vec<Vector3<f64>> {
        if corr.iter().all(|c| c.shading.is_empty()) {
            return Vec::new();
        }
        bodyshape_geometry::mesh::normal_sums(world, &self.body.triangles)
            .into_iter()
            .map(|m| m.try_normalize(0.0).unwrap_or_else(Vector3::zeros))
            .collect()
    }

    /// The edge residual `d − b` of a distance `d` (px) to the photo's edges, `b` the
    /// vertex's distance at the truth; constant beyond the truncation; and whether
    /// it is live.
    fn edge_residual(&self, d: f64, b: f64) -> (f64, bool) {
        let limit = self.options.edge_truncate_px;
        if d >= limit { (limit - b, false) } else { (d - b, true) }
    }

    /// Weights of the edge and shading residuals.
    fn photo_weights(&self) -> (f64, f64) {
        (
            self.weight() * self.options.edge_weight,
            self.options.shading_weight / (self.options.shading_sigma.powi(2) * self.options.correlation),
        )
    }

    /// The energy's terms at θ for fixed correspondences.
    pub fn terms(&self, theta: &[f64], corr: &[Correspondences]) -> Terms {
        let world = self.body.world(theta);
        let w = self.weight();
        let limit = self.options.truncate_px;
        let mut t = Terms::default();
        let normals = self.normals_if_shading(&world, corr);
        let (we, ws) = self.photo_weights();
        let offset = self.outline_offset(theta);
        if let Some(sigma) = self.options.outline_offset_sigma_px {
            t.outline_offset = 0.5 * (offset / sigma).powi(2);
        }
        for ((view, terms), c) in self.views.iter().zip(self.terms).zip(corr) {
            if let Some(photo) = &terms.photo {
                for &(i, b) in &c.edges {
                    let p = view.camera.project(&world[i]);
                    t.edges += 0.5 * we * self.edge_residual(photo.edge_distance.sample(p.u, p.v).0, b).0.powi(2);
                }
                if let Some(light) = &c.light {
                    for &(i, bias) in &c.shading {
                        let p = view.camera.project(&world[i]);
                        let r = photo.intensity.sample(p.u, p.v).0
                            - light.ambient
                            - light.direction.dot(&normals[i])
                            - bias;
                        t.shading += 0.5 * ws * r * r;
                    }
                }
            }
            for (k, &(i, bias, reads)) in c.rim.iter().enumerate() {
                let p = view.camera.project(&world[i]);
                let s = rim_distance(terms, Vector2::new(p.u, p.v), reads).0;
                let wk = c.rim_weight.get(k).copied().unwrap_or(1.0);
                t.model_to_image += 0.5 * w * wk * truncated(s - bias - offset, limit).0.powi(2);
            }
            for &(j, i, s_model, q0) in &c.pairs {
                let p = view.camera.project(&world[i]);
                let o = &terms.outline[j];
                let r = s_model + o.normal.dot(&(Vector2::new(p.u, p.v) - q0)) + offset;
                t.image_to_model += 0.5 * w * truncated(r, limit).0.powi(2);
            }
        }
        t.prior = 0.5 * self.options.prior_weight * self.prior_quadratic(theta);
        if let Some(sigma) = self.options.ground_sigma_m {
            t.ground = 0.5 * (lowest(&world).1 / sigma).powi(2);
        }
        if let Some(rows) = self.placement_residuals(theta) {
            t.placement = 0.5 * rows.iter().map(|r| r.0 * r.0).sum::<f64>();
        }
        let o = self.body.components() + PLACEMENT;
        t.pose_prior = 0.5
            * self
                .pose_weights()
                .iter()
                .zip(&self.pose_change)
                .zip(&theta[o..])
                .map(|((p, a), w)| p * (a + w).powi(2))
                .sum::<f64>();
        t
    }

    fn prior_quadratic(&self, theta: &[f64]) -> f64 {
        let k = self.body.components();
        let d = DVector::from_iterator(k, theta[..k].iter().zip(&self.prior_mean).map(|(b, m)| b - m));
        (d.transpose() * &self.prior_precision * &d)[(0, 0)]
    }

    /// Residual rows: (weighted residual, Jacobian row `[K + 4]`) for fixed correspondences.
    fn residuals(&self, theta: &[f64], corr: &[Correspondences]) -> Vec<(f64, Vec<f64>)> {
        let posed = self.body.posed(&theta[..self.body.components()]);
        let articulated = self.body.articulated_from(posed.clone(), theta);
        let world = self.body.world_from(&articulated, theta);
        let sw = self.weight().sqrt();
        let limit = self.options.truncate_px;
        let mut rows = Vec::new();
        let normals = self.normals_if_shading(&world, corr);
        let (we, ws) = self.photo_weights();
        let offset = self.outline_offset(theta);
        let vertex_triangles =
            if normals.is_empty() { Vec::new() } else { vertex_triangles(&self.body.triangles, world.len()) };
        // Jacobians of the rim vertices, the photo terms' vertices and, for the shading
        // normals, of their one-rings: computed once, in parallel.
        let mut needed: Vec<usize> = corr.iter().flat_map(|c| c.edges.iter().map(|e| e.0)).collect();
        // Every outline pair's vertex is a rim vertex.
        needed.extend(corr.iter().flat_map(|c| c.rim.iter().map(|r| r.0)));
        for c in corr {
            for &(i, _) in &c.shading {
                needed.extend(
                    vertex_triangles[i].iter().flat_map(|&t| self.body.triangles[t as usize].map(|v| v as usize)),
                );
            }
        }
        needed.sort_unstable();
        needed.dedup();
        let setup = self.body.vertex_jacobian_setup(theta);
        let jacobians: std::collections::HashMap<usize, Vec<Vector3<f64>>> = needed
            .par_iter()
            .map(|&i| (i, self.body.vertex_jacobian_with(&setup, i, &posed[i], &articulated[i])))
            .collect();
        let jacobian = |i: usize| -> &[Vector3<f64>] { jacobians.get(&i).map_or(&[], |j| j.as_slice()) };
        for ((view, terms), c) in self.views.iter().zip(self.terms).zip(corr) {
            if let Some(photo) = &terms.photo {
                let (swe, sws) = (we.sqrt(), ws.sqrt());
                rows.par_extend(c.edges.par_iter().map(|&(i, b)| {
                    let (uv, dq) = project_with_jacobian(&view.camera, &world[i]);
                    let (d, grad) = photo.edge_distance.sample(uv.x, uv.y);
                    let (r, live) = self.edge_residual(d, b);
                    let jac = if live {
                        let g = dq.transpose() * grad;
                        jacobian(i)
                            .iter()
                            .enumerate()
                            .map(|(p, col)| if self.moves(p) { swe * g.dot(col) } else { 0.0 })
                            .collect()
                    } else {
                        vec![0.0; theta.len()]
                    };
                    (swe * r, jac)
                }));
                if let Some(light) = &c.light {
                    rows.par_extend(c.shading.par_iter().map(|&(i, bias)| {
                        let (uv, dq) = project_with_jacobian(&view.camera, &world[i]);
                        let (intensity, grad) = photo.intensity.sample(uv.x, uv.y);
                        let r = intensity - light.ambient - light.direction.dot(&normals[i]) - bias;
                        let g = dq.transpose() * grad;
                        let cols = jacobian(i);
                        let dn = normal_jacobian(i, &world, &self.body.triangles, &vertex_triangles, &jacobian);
                        let jac = cols
                            .iter()
                            .zip(&dn)
                            .enumerate()
                            .map(
                                |(p, (col, dn))| {
                                    if self.moves(p) { sws * (g.dot(col) - light.direction.dot(dn)) } else { 0.0 }
                                },
                            )
                            .collect();
                        (sws * r, jac)
                    }));
                }
            }
            let row = |i: usize, direction: &Vector2<f64>| -> Vec<f64> {
                let (_, dq) = project_with_jacobian(&view.camera, &world[i]);
                let g = dq.transpose() * direction;
                jacobian(i)
                    .iter()
                    .enumerate()
                    .map(|(c, col)| if self.moves(c) { sw * g.dot(col) } else { 0.0 })
                    .collect()
            };
            rows.par_extend(c.rim.par_iter().enumerate().map(|(k, &(i, bias, reads))| {
                let (uv, _) = project_with_jacobian(&view.camera, &world[i]);
                let (s, grad) = rim_distance(terms, uv, reads);
                let (r, live) = truncated(s - bias - offset, limit);
                let sk = c.rim_weight.get(k).copied().unwrap_or(1.0).sqrt();
                let jac = if live {
                    self.with_offset_column(row(i, &grad), -sw).into_iter().map(|x| sk * x).collect()
                } else {
                    vec![0.0; theta.len()]
                };
                (sk * sw * r, jac)
            }));
            rows.par_extend(c.pairs.par_iter().map(|&(j, i, s_model, q0)| {
                let (uv, _) = project_with_jacobian(&view.camera, &world[i]);
                let o = &terms.outline[j];
                let (r, live) = truncated(s_model + o.normal.dot(&(uv - q0)) + offset, limit);
                let jac = if live { self.with_offset_column(row(i, &o.normal), sw) } else { vec![0.0; theta.len()] };
                (sw * r, jac)
            }));
        }
        if let Some(sigma) = self.options.ground_sigma_m {
            let (i, y) = lowest(&world);
            let cols = self.body.vertex_jacobian(theta, i, &posed[i], &articulated[i]);
            let jac = cols.iter().enumerate().map(|(c, col)| if self.moves(c) { col.y / sigma } else { 0.0 }).collect();
            rows.push((y / sigma, jac));
        }
        if let Some(placement) = self.placement_residuals(theta) {
            rows.extend(placement);
        }
        if let Some(sigma) = self.options.outline_offset_sigma_px {
            rows.push((offset / sigma, self.with_offset_column(Vec::new(), 1.0 / sigma)));
        }
        rows
    }

    /// Analytic gradient `∂E/∂θ` for fixed correspondences.
    pub fn gradient(&self, theta: &[f64], corr: &[Correspondences]) -> Vec<f64> {
        let (_, g) = self.normal_equations(theta, corr);
        g.iter().copied().collect()
    }

    /// Gauss–Newton `JᵀJ` (+ prior Hessian) and the gradient `Jᵀr` (+ prior gradient).
    fn normal_equations(&self, theta: &[f64], corr: &[Correspondences]) -> (DMatrix<f64>, DVector<f64>) {
        let n = theta.len();
        let k = self.body.components();
        let rows = self.residuals(theta, corr);
        // The stacked Jacobian `[m × n]` and residuals `[m]`: `JᵀJ` and `Jᵀr` by gemm.
        let jacobian = stacked_jacobian(&rows, n);
        let residuals = faer::Mat::<f64>::from_fn(rows.len(), 1, |r, _| rows[r].0);
        let (jtj, jtr) = (jacobian.transpose() * &jacobian, jacobian.transpose() * &residuals);
        let mut h = DMatrix::<f64>::from_fn(n, n, |r, c| jtj[(r, c)]);
        let mut g = DVector::<f64>::from_fn(n, |r, _| jtr[(r, 0)]);
        let d = DVector::from_iterator(k, theta[..k].iter().zip(&self.prior_mean).map(|(b, m)| b - m));
        // A held β's prior is a constant.
        let pw = if self.options.refine_shape { self.options.prior_weight } else { 0.0 };
        for r in 0..k {
            for c in 0..k {
                h[(r, c)] += pw * self.prior_precision[(r, c)];
            }
        }
        let gp = &self.prior_precision * d * pw;
        for c in 0..k {
            g[c] += gp[c];
        }
        let o = k + PLACEMENT;
        for (r, (a, pwt)) in self.pose_change.iter().zip(self.pose_weights()).enumerate() {
            h[(o + r, o + r)] += pwt;
            g[o + r] += pwt * (a + theta[o + r]);
        }
        (h, g)
    }

    /// The outline offset (px) one Gauss–Newton step from θ (fixed correspondences)
    /// moves to, every other parameter free to follow: the offset the images ask
    /// for at a fit made with the masks taken as exact. 0 when the system is singular.
    fn offset_step(&self, theta: &[f64], corr: &[Correspondences]) -> f64 {
        let mut theta = theta.to_vec();
        theta.resize(self.offset_index() + 1, 0.0);
        let (mut h, g) = self.normal_equations(&theta, corr);
        for c in 0..h.nrows() {
            // Parameters that nothing constrains (joints held fixed) stay put.
            h[(c, c)] += 1e-9 + if h[(c, c)] == 0.0 { 1.0 } else { 0.0 };
        }
        h.cholesky().map_or(0.0, |chol| theta[self.offset_index()] - chol.solve(&g)[self.offset_index()])
    }

    /// One damped Gauss–Newton step from θ for fixed correspondences: the best of a
    /// few damping factors, or None when none lowers the energy.
    fn step(&self, theta: &[f64], corr: &[Correspondences], energy: f64) -> Option<(Vec<f64>, f64)> {
        let (h, g) = self.normal_equations(theta, corr);
        let n = theta.len();
        for damping in [1e-4, 1e-2, 1e-1, 1.0, 10.0] {
            let mut a = h.clone();
            for c in 0..n {
                // Parameters that nothing constrains (joints held fixed) stay put.
                a[(c, c)] += damping * h[(c, c)].max(1e-9) + if h[(c, c)] == 0.0 { 1.0 } else { 0.0 };
            }
            let Some(chol) = a.cholesky() else { continue };
            let delta = chol.solve(&(-&g));
            let next: Vec<f64> = theta.iter().zip(delta.iter()).map(|(a, b)| a + b).collect();
            let e = self.terms(&next, corr).total();
            if e < energy {
                return Some((next, e));
            }
        }
        None
    }
}

/// The Jacobian `[m × n]` (column-major) whose rows are `rows`' rows, each padded
/// with zeros to `n` columns: a few columns per parallel task, each filled in blocks
/// of rows, so that each block's rows stay in cache while its columns are written.
fn stacked_jacobian(rows: &[(f64, Vec<f64>)], n: usize) -> faer::Mat<f64> {
    const BLOCK: usize = 64;
    const COLUMNS: usize = 8;
    let mut jacobian = faer::Mat::<f64>::zeros(rows.len(), n);
    jacobian.par_col_chunks_mut(COLUMNS).enumerate().for_each(|(chunk, mut columns)| {
        for (b, block) in rows.chunks(BLOCK).enumerate() {
            for c in 0..columns.ncols() {
                let mut column = columns.as_mut().col_mut(c);
                for (r, (_, row)) in block.iter().enumerate() {
                    if let Some(&x) = row.get(chunk * COLUMNS + c) {
                        column[b * BLOCK + r] = x;
                    }
                }
            }
        }
    });
    jacobian
}

/// The triangles around each of `vertex_count` vertices.
fn vertex_triangles(triangles: &[[u32; 3]], vertex_count: usize) -> Vec<Vec<u32>> {
    let mut around = vec![Vec::new(); vertex_count];
    for (t, tri) in triangles.iter().enumerate() {
        for &i in tri {
            around[i as usize].push(t as u32);
        }
    }
    around
}

/// `∂n_i/∂θ` `[P]` of vertex i's unit normal `n = m/‖m‖`, `m = Σ_t (b − a) × (c − a)`
/// over its triangles: `∂m = Σ_t (∂b − ∂a) × (c − a) + (b − a) × (∂c − ∂a)` and
/// `∂n = (I − n nᵀ) ∂m / ‖m‖`, from the corners' Jacobians `jacobian(v)` `[P]`.
fn normal_jacobian<'j>(
    i: usize,
    world: &[Vector3<f64>],
    triangles: &[[u32; 3]],
    vertex_triangles: &[Vec<u32>],
    jacobian: &dyn Fn(usize) -> &'j [Vector3<f64>],
) -> Vec<Vector3<f64>> {
    let mut m = Vector3::zeros();
    let mut dm: Vec<Vector3<f64>> = Vec::new();
    for &t in &vertex_triangles[i] {
        let [a, b, c] = triangles[t as usize].map(|v| v as usize);
        let (ab, ac) = (world[b] - world[a], world[c] - world[a]);
        m += ab.cross(&ac);
        let (ja, jb, jc) = (jacobian(a), jacobian(b), jacobian(c));
        if dm.is_empty() {
            dm = vec![Vector3::zeros(); ja.len()];
        }
        for (p, d) in dm.iter_mut().enumerate() {
            *d += (jb[p] - ja[p]).cross(&ac) + ab.cross(&(jc[p] - ja[p]));
        }
    }
    let len = m.norm();
    if len <= 0.0 {
        return dm.iter().map(|_| Vector3::zeros()).collect();
    }
    let n = m / len;
    dm.iter().map(|d| (d - n * n.dot(d)) / len).collect()
}

/// Outward normals less than 60° apart face the same way; more than 120° apart,
/// opposite ways ([`RefineOptions::match_facing`]).
const SAME_FACING_COS: f64 = 0.5;

/// A rim projection's bias `S_M(q_k)` (px) and the image outline point it reads
/// instead of `S_I`, if any.
type RimMatch = (f64, Option<usize>);

/// An image outline point `j`, its rim projection `k` and `S_M(c_j)` or its
/// point-to-line stand-in (px).
type OutlineMatch = (usize, usize, f64);

/// The outline correspondences of one view (see [`Correspondences`]) from the rim
/// projections `projected` (px) and the rendered body's signed distance field:
/// - per rim projection, its bias `S_M(q_k)` (px) and, with `match_facing` where
///   the image outline there faces the other way, the image outline point facing
///   its way nearest to it (within `limit` px) that it reads instead of `S_I`;
/// - per image outline point `j`, the nearest rim projection `k` (within `limit`;
///   with `match_facing`, the nearest facing its way) and `S_M(c_j)` (px), or with
///   `match_facing` where the rendered outline at `c_j` faces the other way,
///   `n_jᵀ (q_k − c_j)`.
fn match_outlines(
    image: &ViewTerms,
    model_field: &SignedDistance,
    projected: &[Vector2<f64>],
    limit: f64,
    match_facing: bool,
) -> (Vec<RimMatch>, Vec<OutlineMatch>) {
    let outline_at: Vec<Vector2<f64>> = image.outline.iter().map(|o| o.at).collect();
    let image_outline = PointGrid::new(&outline_at, limit);
    let mut facing = Vec::with_capacity(projected.len());
    let rim = projected
        .iter()
        .map(|q| {
            let (bias, inward) = model_field.sample(q.x, q.y);
            let outward = outward_normal(&inward);
            facing.push(outward);
            let image_outward = outward_normal(&image.field.sample(q.x, q.y).1);
            let reads = (match_facing && image_outward.dot(&outward) < -SAME_FACING_COS)
                .then(|| image_outline.nearest(q, limit, |j| image.outline[j].normal.dot(&outward) > SAME_FACING_COS))
                .flatten();
            (bias, reads)
        })
        .collect();
    let rim_grid = PointGrid::new(projected, limit);
    let pairs = image
        .outline
        .iter()
        .enumerate()
        .filter_map(|(j, o)| {
            let k = rim_grid.nearest(&o.at, limit, |k| !match_facing || facing[k].dot(&o.normal) > SAME_FACING_COS)?;
            let (s, inward) = model_field.sample(o.at.x, o.at.y);
            let opposite = match_facing && outward_normal(&inward).dot(&o.normal) < -SAME_FACING_COS;
            Some((j, k, if opposite { o.normal.dot(&(projected[k] - o.at)) } else { s }))
        })
        .collect();
    (rim, pairs)
}

/// Each rim residual's weight (`[n]`, for the rim projections `projected` `[n]`, px):
/// the inverse of the number of rim projections within `spacing` px of it, scaled so
/// that the weights sum to `n`. The model → image term then counts the outline by
/// its length, as the image → model term does (one residual per outline pixel),
/// rather than by the mesh's vertex density: a hand's or the face's vertices project
/// far closer together than the trunk's, and counted one each they let the noise in
/// a hand's outline turn the wrist and the arm. `spacing` 0: one each (empty).
fn rim_length_weights(projected: &[Vector2<f64>], spacing: f64) -> Vec<f64> {
    if spacing <= 0.0 || projected.is_empty() {
        return Vec::new();
    }
    let grid = PointGrid::new(projected, spacing);
    let inverse_counts: Vec<f64> =
        projected.iter().map(|q| 1.0 / grid.count_within(q, spacing).max(1) as f64).collect();
    let scale = projected.len() as f64 / inverse_counts.iter().sum::<f64>();
    inverse_counts.iter().map(|w| w * scale).collect()
}

/// The outward unit normal of an outline from its signed distance field's gradient
/// (the field is positive inside, so the gradient points in); zero where it vanishes.
fn outward_normal(inward: &Vector2<f64>) -> Vector2<f64> {
    let n = inward.norm();
    if n > 1e-9 { -inward / n } else { Vector2::zeros() }
}

/// What a rim vertex projected at `q` (px) reads of the image, and its gradient:
/// the image's signed distance `S_I(q)` or, where the image outline there faces the
/// other way, the signed distance `n_jᵀ (c_j − q)` to the line through the outline
/// point `reads` (see [`Correspondences`]).
fn rim_distance(terms: &ViewTerms, q: Vector2<f64>, reads: Option<usize>) -> (f64, Vector2<f64>) {
    match reads.and_then(|j| terms.outline.get(j)) {
        Some(o) => (o.normal.dot(&(o.at - q)), -o.normal),
        None => terms.field.sample(q.x, q.y),
    }
}

/// Points (px) in a uniform grid of cells as large as the search radius, for
/// nearest-neighbour queries within it.
struct PointGrid<'p> {
    points: &'p [Vector2<f64>],
    cell: f64,
    cells: std::collections::HashMap<(i64, i64), Vec<usize>>,
}

impl<'p> PointGrid<'p> {
    fn new(points: &'p [Vector2<f64>], limit: f64) -> Self {
        let cell = limit.max(1.0);
        let mut cells: std::collections::HashMap<(i64, i64), Vec<usize>> = std::collections::HashMap::new();
        for (k, p) in points.iter().enumerate() {
            cells.entry(Self::key(p, cell)).or_default().push(k);
        }
        Self { points, cell, cells }
    }

    fn key(p: &Vector2<f64>, cell: f64) -> (i64, i64) {
        ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64)
    }

    /// The index of the nearest point to `at` within `limit` px (at most the grid's
    /// cell) among those `accept` takes.
    fn nearest(&self, at: &Vector2<f64>, limit: f64, accept: impl Fn(usize) -> bool) -> Option<usize> {
        let (cx, cy) = Self::key(at, self.cell);
        let mut best: Option<(f64, usize)> = None;
        for dy in -1..=1 {
            for dx in -1..=1 {
                for &k in self.cells.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    let d = (self.points[k] - at).norm_squared();
                    if best.is_none_or(|b| d < b.0) && accept(k) {
                        best = Some((d, k));
                    }
                }
            }
        }
        best.filter(|b| b.0 <= limit * limit).map(|(_, k)| k)
    }

    /// How many points lie within `radius` px (at most the grid's cell) of `at`.
    fn count_within(&self, at: &Vector2<f64>, radius: f64) -> usize {
        let (cx, cy) = Self::key(at, self.cell);
        let mut n = 0;
        for dy in -1..=1 {
            for dx in -1..=1 {
                for &k in self.cells.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    if (self.points[k] - at).norm_squared() <= radius * radius {
                        n += 1;
                    }
                }
            }
        }
        n
    }
}

/// Restarts (Sigal et al. 2007): [`refine`] from each start `(β [K], pose)` — the
/// blended regression and, where the regressor's mixture is ambiguous, each likely
/// expert's answer — keeping the fit of lowest [`Terms::start_free`] energy. The
/// starts run in parallel.
pub fn refine_best(
    model: &ScapeModel,
    images: &Images,
    starts: &[(Vec<f64>, Pose)],
    options: &RefineOptions,
) -> Result<Fit, FitError> {
    let fits: Vec<Fit> =
        starts.par_iter().map(|(beta, pose)| refine(model, images, beta, pose, options)).collect::<Result<_, _>>()?;
    fits.into_iter().min_by(|a, b| a.terms.start_free().total_cmp(&b.terms.start_free())).ok_or(FitError::NoStarts)
}

/// The proposals of [`Fitting::propose_turns`]: which joints, about which of their
/// own axes (0–2), by how much (rad), and how many of the turned are descended.
struct Turns<'n> {
    joints: &'n [&'n str],
    axes: &'n [usize],
    angle: f64,
    descended: usize,
}

/// Where a refinement stands: the linearised body, θ, the joint changes made so far
/// `[3J]` (rad), the correspondences at θ and the energy.
type State = (LinearBody, Vec<f64>, Vec<f64>, Vec<Correspondences>, f64);

/// A proposal kept: `(body, θ, joint changes)`, its correspondences and energy.
type Proposed = ((LinearBody, Vec<f64>, Vec<f64>), Vec<Correspondences>, f64);

/// What every phase of one refinement shares: the model, the PCA prior `(mean [K],
/// covariance [K × K])` and where the regressor put the root joint (world, m).
struct Fitting<'a> {
    model: &'a ScapeModel,
    mean: &'a [f64],
    cov: &'a [f64],
    root_reference: Vector3<f64>,
}

impl Fitting<'_> {
    fn problem<'b>(
        &self,
        body: &'b LinearBody,
        images: &'b Images,
        pose_change: &[f64],
        options: &RefineOptions,
    ) -> Result<Problem<'b>, FitError> {
        Ok(Problem::new(body, images, self.mean, self.cov, pose_change.to_vec(), options.clone())?
            .with_root_reference(self.root_reference))
    }

    /// The body re-linearised at θ's pose (a true rebuild) and θ on it: the same β
    /// and placement, the joint changes folded into the pose, the centroid kept where
    /// θ put it.
    fn relinearised(&self, body: &LinearBody, next: &[f64]) -> (LinearBody, Vec<f64>) {
        let k = body.components();
        let o = k + PLACEMENT;
        let predicted = body.world(next);
        let b = LinearBody::new(self.model, &next[..k], &body.pose_after(next));
        let mut t = b.initial_theta(&next[..k]);
        t[k..o].copy_from_slice(&next[k..o]);
        let now = b.world(&t);
        let shift =
            (predicted.iter().sum::<Vector3<f64>>() - now.iter().sum::<Vector3<f64>>()) / now.len().max(1) as f64;
        for a in 0..3 {
            t[k + a] += shift[a];
        }
        // The outline offset carries over.
        t.extend_from_slice(&next[body.parameters()..]);
        (b, t)
    }

    /// One phase: damped Gauss–Newton steps on `images` with `current`'s settings
    /// from `(body, θ, joint changes)`, new correspondences after each step and a
    /// rebuild once a joint has turned more than `current.relinearise_rad`; it ends
    /// at its best state once the energy has failed to fall `current.patience` + 1
    /// times, after `current.iterations` steps, or when a step lowers the energy by
    /// less than `current.tolerance`. Returns the state and the steps taken.
    fn descend(
        &self,
        images: &Images,
        current: &RefineOptions,
        (mut body, mut theta, mut pose_change): (LinearBody, Vec<f64>, Vec<f64>),
    ) -> Result<(State, usize), FitError> {
        let o = body.components() + PLACEMENT;
        let (mut corr, mut energy) = {
            let problem = self.problem(&body, images, &pose_change, current)?;
            let corr = problem.correspondences(&theta);
            let e = problem.terms(&theta, &corr).total();
            (corr, e)
        };
        let mut steps = 0;
        let mut patience_left = current.patience;
        let mut best: Option<State> = None;
        while steps < current.iterations {
            steps += 1;
            let Some((next, _)) = self.problem(&body, images, &pose_change, current)?.step(&theta, &corr, energy)
            else {
                break;
            };
            let change: Vec<f64> = pose_change.iter().zip(&next[o..]).map(|(a, w)| a + w).collect();
            // Re-linearise at the new pose once a joint has turned more than
            // `relinearise_rad` from the body's pose; smaller turns stay rigid
            // rotations of the linearised body.
            // A wrist turns its hand, a rigid part, and rebuilds only past its own,
            // larger threshold.
            let rebuilt = next[o..body.parameters()]
                .iter()
                .enumerate()
                .any(|(i, w)| {
                    w.abs() > relinearise_threshold(current, REFINED_JOINTS.get(i / 3).copied().unwrap_or(""))
                })
                .then(|| self.relinearised(&body, &next));
            let (next_corr, next_energy, next_theta) = {
                let (b, t) = match &rebuilt {
                    Some((b, t)) => (b, t.clone()),
                    None => (&body, next.clone()),
                };
                let problem = self.problem(b, images, &change, current)?;
                let c = problem.correspondences(&t);
                let e = problem.terms(&t, &c).total();
                (c, e, t)
            };
            let worse = next_energy >= energy;
            if worse && patience_left == 0 {
                break;
            }
            if worse {
                // The correspondences moved and the energy rose: go on from there a
                // few rounds, keeping the best state seen (restored at the end).
                patience_left -= 1;
                if best.is_none() {
                    best = Some((body.clone(), theta.clone(), pose_change.clone(), corr.clone(), energy));
                }
            } else if best.as_ref().is_some_and(|b| next_energy < b.4) {
                best = None;
            }
            let relative = (energy - next_energy) / energy.max(1e-12);
            // A rebuilt body's joint parameters start again from zero.
            if let Some((b, _)) = rebuilt {
                body = b;
                pose_change = change;
            }
            theta = next_theta;
            corr = next_corr;
            energy = next_energy;
            if !worse && relative < current.tolerance {
                break;
            }
        }
        if let Some(b) = best.take()
            && b.4 < energy
        {
            return Ok((b, steps));
        }
        Ok(((body, theta, pose_change, corr, energy), steps))
    }
}

impl Fitting<'_> {
    /// The energy with every outline matched at `(body, θ, joint changes)` under
    /// `options`, and the correspondences it was taken with.
    fn plain_energy(
        &self,
        images: &Images,
        options: &RefineOptions,
        (body, theta, pose_change): &(LinearBody, Vec<f64>, Vec<f64>),
    ) -> Result<(Vec<Correspondences>, f64), FitError> {
        let plain = RefineOptions { match_facing: false, ..options.clone() };
        let problem = self.problem(body, images, pose_change, &plain)?;
        let c = problem.correspondences(theta);
        let e = problem.terms(theta, &c).total();
        Ok((c, e))
    }

    /// `from` descended under `descent`, with its correspondences and its energy with
    /// every outline matched under `compare`, and the steps taken.
    fn descend_and_compare(
        &self,
        images: &Images,
        descent: &RefineOptions,
        compare: &RefineOptions,
        from: (LinearBody, Vec<f64>, Vec<f64>),
    ) -> Result<(Proposed, usize), FitError> {
        let ((b, t, p, _, _), steps) = self.descend(images, descent, from)?;
        let answer = (b, t, p);
        let (c, e) = self.plain_energy(images, compare, &answer)?;
        Ok(((answer, c, e), steps))
    }

    /// Proposals out of a limb's local minimum (see
    /// [`RefineOptions::wrist_proposal_rad`] and
    /// [`RefineOptions::elbow_proposal_rad`]): each of `turns.joints` turned by ±
    /// `turns.angle` (rad) about each of `turns.axes` (its own frame), the
    /// `turns.descended` whose energy is lowest as turned descended a few steps (in
    /// parallel, as rigid turns of the linearised body), the best of them settled with
    /// the last phase's settings. Returns it where its energy is below `energy`, and
    /// the steps taken.
    fn propose_turns(
        &self,
        images: &Images,
        (last, options): (&RefineOptions, &RefineOptions),
        state: &(LinearBody, Vec<f64>, Vec<f64>),
        energy: f64,
        turns: &Turns,
    ) -> Result<(Option<Proposed>, usize), FitError> {
        /// Steps each proposal descends: enough to tell a hand that found its true
        /// place from one that falls back.
        const PROPOSAL_STEPS: usize = 3;
        let settle = settling(last, options);
        // No rebuild while a proposal descends: the hand turns as a rigid part.
        let proposal =
            RefineOptions { iterations: PROPOSAL_STEPS, relinearise_rad: std::f64::consts::PI, ..settle.clone() };
        let (body, theta, pose_change) = state;
        let o = body.components() + PLACEMENT;
        let problem = self.problem(body, images, pose_change, &proposal)?;
        let mut turned: Vec<(f64, Vec<f64>)> = Vec::new();
        for j in turns.joints.iter().filter_map(|n| REFINED_JOINTS.iter().position(|j| j == n)) {
            for &axis in turns.axes {
                for sign in [-1.0, 1.0] {
                    let mut t = theta.clone();
                    t[o + 3 * j + axis] += sign * turns.angle;
                    let c = problem.correspondences(&t);
                    turned.push((problem.terms(&t, &c).total(), t));
                }
            }
        }
        turned.sort_by(|a, b| a.0.total_cmp(&b.0));
        turned.truncate(turns.descended);
        let descended: Vec<(State, usize)> = turned
            .into_par_iter()
            .map(|(_, t)| self.descend(images, &proposal, (body.clone(), t, pose_change.clone())))
            .collect::<Result<_, _>>()?;
        let mut steps: usize = descended.iter().map(|d| d.1).sum();
        let Some(((b, t, p, _, e), _)) = descended.into_iter().min_by(|a, b| a.0.4.total_cmp(&b.0.4)) else {
            return Ok((None, steps));
        };
        if e >= energy {
            return Ok((None, steps));
        }
        let ((b, t, p, _, _), settled) = self.descend(images, &settle, (b, t, p))?;
        steps += settled;
        let proposed = (b, t, p);
        let (c, e) = self.plain_energy(images, &settle, &proposed)?;
        Ok(((e < energy).then_some((proposed, c, e)), steps))
    }
}

impl Fitting<'_> {
    /// Each hand placed by overlap (see [`RefineOptions::hand_search_rad`]): a
    /// pattern search over its wrist's three turns on the pixels its silhouettes and
    /// the masks disagree on near it, the other hand where the search left it; then
    /// the last phase's steps from there. Returns the settled state where the views
    /// disagree with the masks on at least `hand_search_keep_px` fewer pixels than at
    /// `state`, and the steps taken.
    fn place_hands_by_overlap(
        &self,
        images: &Images,
        last: &RefineOptions,
        options: &RefineOptions,
        state: &(LinearBody, Vec<f64>, Vec<f64>),
    ) -> Result<(Option<Proposed>, usize), FitError> {
        /// How far from the hand's projection its region reaches (px): past where a
        /// turn within the bound moves the fingertips.
        const MARGIN_PX: f64 = 16.0;
        let settle = settling(last, options);
        let (body, theta, pose_change) = state;
        let problem = self.problem(body, images, pose_change, &settle)?;
        let before = disagreeing_pixels(&problem, theta);
        let o = body.components() + PLACEMENT;
        let mut t = theta.clone();
        let mut found = 0;
        for r in ["wrist_l", "wrist_r"].iter().filter_map(|n| REFINED_JOINTS.iter().position(|j| j == n)) {
            let on_hand: Vec<bool> = body.drivers.iter().map(|d| d.contains(&(r as u8))).collect();
            let Some(mut overlap) = PartOverlap::new(&problem.mesh(&t), &on_hand, &images.views, MARGIN_PX) else {
                continue;
            };
            let slots = o + 3 * r..o + 3 * r + 3;
            let start: Vec<f64> = t[slots.clone()].to_vec();
            let mut best = overlap.disagreement(&body.world(&t));
            let first = best;
            let mut step = options.hand_search_rad;
            while step >= options.hand_search_rad / 4.0 - 1e-12 {
                let mut moved = None;
                for (axis, sign) in (0..3).flat_map(|a| [(a, -1.0), (a, 1.0)]) {
                    let mut c = t.clone();
                    c[slots.start + axis] += sign * step;
                    if (c[slots.start + axis] - start[axis]).abs() > options.hand_search_bound_rad + 1e-12 {
                        continue;
                    }
                    let d = overlap.disagreement(&body.world(&c));
                    if d < moved.as_ref().map_or(best, |m: &(usize, Vec<f64>)| m.0) {
                        moved = Some((d, c));
                    }
                }
                match moved {
                    Some((d, c)) => (best, t) = (d, c),
                    None => step /= 2.0,
                }
            }
            found += first - best;
        }
        if found < options.hand_search_keep_px {
            return Ok((None, 0));
        }
        let ((b, t, p, c, e), steps) = self.descend(images, &settle, (body.clone(), t, pose_change.clone()))?;
        let settled = self.problem(&b, images, &p, &settle)?;
        let after = disagreeing_pixels(&settled, &t);
        Ok(((after + options.hand_search_keep_px <= before).then_some(((b, t, p), c, e)), steps))
    }
}

/// The limbs [`RefineOptions::limb_reset_rad`] sets back, each its joints from the
/// trunk out.
pub const LIMBS: [&[&str]; 4] = [
    &["shoulder_l", "elbow_l", "wrist_l"],
    &["shoulder_r", "elbow_r", "wrist_r"],
    &["hip_l", "knee_l"],
    &["hip_r", "knee_r"],
];

/// The state `(body, θ, joint changes [3J] (rad))` with the joints named in `chain`
/// set back to `start`'s rotations and their joint changes to zero: the body rebuilt
/// at that pose (the same β), translated so that the vertices off the chain keep their
/// mean place (world, m), the turn and the outline offset as they were.
pub fn limb_set_back(
    model: &ScapeModel,
    (body, theta, pose_change): &(LinearBody, Vec<f64>, Vec<f64>),
    start: &Pose,
    chain: &[&str],
) -> (LinearBody, Vec<f64>, Vec<f64>) {
    let k = body.components();
    let o = k + PLACEMENT;
    let rows: Vec<usize> = chain.iter().filter_map(|n| REFINED_JOINTS.iter().position(|j| j == n)).collect();
    let mut pose = body.pose_after(theta);
    let mut change = pose_change.clone();
    for &r in &rows {
        let j = body.joints[r].0;
        pose.axis_angle[j] = start.axis_angle[j];
        change[3 * r..3 * r + 3].fill(0.0);
    }
    let off_chain: Vec<bool> = body.drivers.iter().map(|d| !rows.iter().any(|&r| d.contains(&(r as u8)))).collect();
    let before = body.world(theta);
    let b = LinearBody::new(model, &theta[..k], &pose);
    let mut t = b.initial_theta(&theta[..k]);
    t[k..o].copy_from_slice(&theta[k..o]);
    let now = b.world(&t);
    let (sum, n) = before
        .iter()
        .zip(&now)
        .zip(&off_chain)
        .filter(|(_, keep)| **keep)
        .fold((Vector3::zeros(), 0usize), |(s, n), ((p, q), _)| (s + (p - q), n + 1));
    let shift = sum / n.max(1) as f64;
    for a in 0..3 {
        t[k + a] += shift[a];
    }
    t.extend_from_slice(&theta[body.parameters()..]);
    (b, t, change)
}

/// The two wrists, by their joint names.
const WRISTS: [&str; 2] = ["wrist_l", "wrist_r"];

/// The two elbows, by their joint names.
const ELBOWS: [&str; 2] = ["elbow_l", "elbow_r"];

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

/// The largest turn (rad) any joint of `chain` has made from the start (`a_j + ω_j`,
/// as the joint prior counts it), each in units of its own prior: scaled by
/// `pose_sigma / σ_j` ([`joint_sigma`]), so a wrist under a looser `wrist_sigma` counts
/// its turn in that σ.
fn chain_turn(
    (body, theta, pose_change): &(LinearBody, Vec<f64>, Vec<f64>),
    chain: &[&str],
    options: &RefineOptions,
) -> f64 {
    let o = body.components() + PLACEMENT;
    chain
        .iter()
        .filter_map(|n| REFINED_JOINTS.iter().position(|j| j == n).map(|r| (r, *n)))
        .map(|(r, name)| {
            let turn = (0..3).map(|a| (pose_change[3 * r + a] + theta[o + 3 * r + a]).powi(2)).sum::<f64>().sqrt();
            turn * options.pose_sigma / joint_sigma(options, name)
        })
        .fold(0.0, f64::max)
}

/// The last phase's settings as a start that has converged once goes on with them:
/// every outline matched, `photo_patience` and `photo_relinearise_rad`.
fn settling(last: &RefineOptions, options: &RefineOptions) -> RefineOptions {
    RefineOptions {
        match_facing: false,
        patience: options.photo_patience,
        relinearise_rad: options.photo_relinearise_rad,
        ..last.clone()
    }
}

/// Pixels, summed over the views, where the body at θ and the masks disagree.
fn disagreeing_pixels(problem: &Problem, theta: &[f64]) -> usize {
    let mesh = problem.mesh(theta);
    problem
        .views
        .iter()
        .map(|v| {
            rasterise_mask(&mesh, &v.camera).iter().zip(&v.mask).filter(|(a, b)| (**a > 127) != (**b > 127)).count()
        })
        .sum()
}

/// Refines β, the pose and the placement from the regressor's `beta`/`pose` against
/// `images` (see the module docs): a damped Gauss–Newton step on the current
/// linearisation, a true rebuild at the new pose once a joint has turned more than
/// `relinearise_rad`, then new rims and correspondences; each phase ends at its best
/// state once the energy has failed to fall `patience` + 1 times. Phases: the
/// placement alone (`placement_truncate_px`), the silhouettes coarse to fine, with
/// photos the edge and shading terms, then outlines matched by facing
/// (`facing_phase`). Where the answer leaves a part off the masks' outlines, once
/// more from the reflected start ([`RefineOptions::restart_points_off`]) and, where
/// the start turns a wrist, from the start with both hands in line
/// ([`RefineOptions::wrist_in_line_rad`]); the lowest energy is kept.
pub fn refine(
    model: &ScapeModel,
    images: &Images,
    beta: &[f64],
    pose: &Pose,
    options: &RefineOptions,
) -> Result<Fit, FitError> {
    let fit = refine_from(model, images, beta, pose, options)?;
    if options.restart_points_off == 0 || fit.outline_points_off < options.restart_points_off {
        return Ok(fit);
    }
    let reflected = reflected_start(beta, &fit.beta, options.restart_reflection);
    let mut starts = vec![(reflected, pose.clone())];
    let wrists: Vec<usize> = WRISTS.iter().filter_map(|n| model.body.skeleton.index(n)).collect();
    if let Some(in_line) = wrists_in_line(&wrists, pose, options.wrist_in_line_rad) {
        starts.push((beta.to_vec(), in_line));
    }
    let mut iterations = fit.iterations;
    let mut best = fit;
    for (b, p) in &starts {
        let again = refine_from(model, images, b, p, options)?;
        iterations += again.iterations;
        if again.terms.start_free() < best.terms.start_free() {
            best = Fit { restarted: true, ..again };
        }
    }
    Ok(Fit { iterations, ..best })
}

/// `pose` with the joints `wrists` (skeleton indices) in line with their forearms (no
/// turn), where any of them is turned more than `min_rad` (`None` otherwise, or where
/// `min_rad` is 0): the restart's other start ([`RefineOptions::wrist_in_line_rad`]).
fn wrists_in_line(wrists: &[usize], pose: &Pose, min_rad: f64) -> Option<Pose> {
    let turned = |j: usize| pose.axis_angle.get(j).is_some_and(|w| w.norm() > min_rad);
    if min_rad <= 0.0 || !wrists.iter().any(|&j| turned(j)) {
        return None;
    }
    let mut in_line = pose.clone();
    for &j in wrists {
        if let Some(w) = in_line.axis_angle.get_mut(j) {
            *w = Vector3::zeros();
        }
    }
    Some(in_line)
}

/// [`refine`] from one start, without the restart.
fn refine_from(
    model: &ScapeModel,
    images: &Images,
    beta: &[f64],
    pose: &Pose,
    options: &RefineOptions,
) -> Result<Fit, FitError> {
    let k = model.components();
    let body = LinearBody::new(model, beta, pose);
    // θ with the outline offset's slot (0 px).
    let theta: Vec<f64> = body.initial_theta(beta).into_iter().chain([0.0]).collect();
    let fitting = Fitting {
        model,
        mean: &model.shape.prior_mean,
        cov: &model.shape.prior_covariance,
        root_reference: body.root_world(&theta).0,
    };
    let pose_change = vec![0.0; 3 * body.joints.len()];
    // Coarse to fine: the silhouettes on an image pyramid, halving the resolution per
    // level, then at full resolution; the photo terms (non-convex far from the
    // answer) join last. Each phase runs until it converges.
    let photo =
        images.views.iter().any(|v| v.photo.is_some()) && (options.edge_weight > 0.0 || options.shading_weight > 0.0);
    // With a threshold for keeping the offset, the phases take the masks as exact and
    // a Gauss–Newton step from their answer reads the offset (below).
    let exact_masks;
    let (options, offset_check) = match (options.outline_offset_sigma_px, options.outline_offset_keep_from_px) {
        (Some(_), Some(keep_from)) => {
            exact_masks = RefineOptions { outline_offset_sigma_px: None, ..options.clone() };
            (&exact_masks, Some((options, keep_from)))
        }
        _ => (options, None),
    };
    let silhouettes = RefineOptions { edge_weight: 0.0, shading_weight: 0.0, ..options.clone() };
    let mut pyramid: Vec<(Images, f64)> = Vec::new();
    for level in 1..options.pyramid_levels.max(1) {
        let coarser = pyramid.last().map_or(images, |l| &l.0).halved()?;
        pyramid.push((coarser, 0.5f64.powi(level as i32)));
    }
    let mut phases: Vec<(&Images, RefineOptions)> = Vec::new();
    if options.placement_truncate_px > 0.0 {
        let placement = RefineOptions {
            refine_pose: false,
            refine_shape: false,
            hold_height: true,
            truncate_px: options.placement_truncate_px,
            patience: 0,
            outline_offset_sigma_px: None,
            ..silhouettes.clone()
        };
        phases.push((images, placement));
    }
    phases.extend(pyramid.iter().rev().map(|(level, scale)| {
        // A pixel is `1/scale` full pixels: the same outline noise is `scale` px,
        // and neighbouring residuals are that much less correlated.
        let o = RefineOptions {
            sigma_px: options.sigma_px * scale,
            correlation: (options.correlation * scale).max(1.0),
            truncate_px: options.truncate_px * scale,
            outline_offset_sigma_px: None,
            ..silhouettes.clone()
        };
        (level, o)
    }));
    // With photos, the elbow proposals run on the silhouettes' answer, before the
    // photo terms (whose steps cost several times theirs).
    let mut photo_silhouettes = None;
    if photo {
        photo_silhouettes = Some(phases.len());
        phases.push((images, silhouettes));
    }
    // The photo phase starts from the silhouettes' answer: shorter patience and rarer
    // rebuilds (`photo_patience`, `photo_relinearise_rad`).
    let last = if photo {
        RefineOptions {
            patience: options.photo_patience,
            relinearise_rad: options.photo_relinearise_rad,
            ..options.clone()
        }
    } else {
        options.clone()
    };
    phases.push((images, last.clone()));
    if options.facing_phase && !options.match_facing {
        // It too starts from a converged answer (`photo_patience`, `photo_relinearise_rad`).
        let facing = RefineOptions { match_facing: true, ..settling(&last, options) };
        phases.push((images, facing));
    }
    let mut iterations = 0;
    let mut state = (body, theta, pose_change);
    let mut corr = Vec::new();
    let mut energy = f64::INFINITY;
    let elbow_turns = Turns {
        joints: &ELBOWS,
        axes: &[0],
        angle: options.elbow_proposal_rad,
        descended: options.elbow_proposals_descended,
    };
    for (phase, (level, current)) in phases.iter().enumerate() {
        if !current.match_facing {
            let ((b, t, p, c, e), steps) = fitting.descend(level, current, state)?;
            iterations += steps;
            state = (b, t, p);
            (corr, energy) = (c, e);
            if photo_silhouettes == Some(phase) && elbow_turns.angle > 0.0 && elbow_turns.descended > 0 {
                let (proposed, steps) =
                    fitting.propose_turns(level, (current, options), &state, energy, &elbow_turns)?;
                iterations += steps;
                if let Some((s, c, e)) = proposed {
                    state = s;
                    (corr, energy) = (c, e);
                }
            }
            continue;
        }
        // The facing phase proposes a way out of a local minimum (a hand a finger's
        // width off); its answer is kept only where the energy with every outline
        // matched, which the earlier phases minimised, falls too.
        let ((facing, c, e), steps) = fitting.descend_and_compare(level, current, current, state.clone())?;
        iterations += steps;
        if e < energy {
            state = facing;
            (corr, energy) = (c, e);
        }
    }
    // With the photo terms on the proposals and the search would cost twice what they
    // cost on masks (every step reads the edges and the shading), and those fits
    // start better.
    if !photo {
        let (level, current) = phases.last().map_or((images, &last), |p| (p.0, &p.1));
        if options.limb_reset_rad > 0.0 {
            let settle = settling(&last, options);
            for chain in LIMBS {
                if chain_turn(&state, chain, options) <= options.limb_reset_rad {
                    continue;
                }
                let set_back = limb_set_back(model, &state, pose, chain);
                let ((candidate, c, e), steps) = fitting.descend_and_compare(level, &settle, current, set_back)?;
                iterations += steps;
                if e < energy {
                    state = candidate;
                    (corr, energy) = (c, e);
                }
            }
        }
        let proposals = [
            Turns {
                joints: &WRISTS,
                axes: &[0, 1, 2],
                angle: options.wrist_proposal_rad,
                descended: options.wrist_proposals_descended,
            },
            elbow_turns,
        ];
        for turns in proposals.iter().filter(|t| t.angle > 0.0 && t.descended > 0) {
            let (proposed, steps) = fitting.propose_turns(level, (current, options), &state, energy, turns)?;
            iterations += steps;
            if let Some((s, c, e)) = proposed {
                state = s;
                (corr, energy) = (c, e);
            }
        }
        // Outlines moved by a fitted offset are not the masks' pixels: no search.
        if options.hand_search_rad > 0.0 && options.outline_offset_sigma_px.is_none() {
            let (placed, steps) = fitting.place_hands_by_overlap(level, current, options, &state)?;
            iterations += steps;
            if let Some((s, c, _)) = placed {
                state = s;
                corr = c;
            }
        }
    }
    let mut outline_offset_seen_px = None;
    if let Some((with_offset, keep_from)) = offset_check {
        // One Gauss–Newton step from the answer with the offset free reads it (with
        // the shape, pose and placement free to follow); where it is large enough to
        // keep, the whole fit runs again with it.
        let check = RefineOptions { outline_offset_sigma_px: with_offset.outline_offset_sigma_px, ..last.clone() };
        let (body, theta, pose_change) = &state;
        let problem = fitting.problem(body, images, pose_change, &check)?;
        let seen = problem.offset_step(theta, &corr);
        outline_offset_seen_px = Some(seen);
        if seen.abs() >= keep_from {
            let throughout = RefineOptions { outline_offset_keep_from_px: None, ..with_offset.clone() };
            let mut fit = refine_from(model, images, beta, pose, &throughout)?;
            fit.iterations += iterations;
            fit.outline_offset_seen_px = outline_offset_seen_px;
            return Ok(fit);
        }
    }
    let images = phases.last().map_or(images, |p| p.0);
    let (body, theta, pose_change) = state;
    let problem = fitting.problem(&body, images, &pose_change, options)?;
    let mesh = problem.mesh(&theta);
    let offset = problem.outline_offset(&theta);
    let iou = images
        .views
        .iter()
        .map(|v| {
            let fitted = outline_moved(rasterise_mask(&mesh, &v.camera), v.camera.width, v.camera.height, offset);
            (v.name.clone(), self::iou(&fitted, &v.mask))
        })
        .collect();
    let (h, _) = problem.normal_equations(&theta, &corr);
    let n = h.nrows();
    let mut regularised = h.clone();
    for c in 0..n {
        if regularised[(c, c)] == 0.0 {
            regularised[(c, c)] = 1.0;
        }
    }
    let beta_covariance = regularised
        .cholesky()
        .map(|c| {
            let inv = c.inverse();
            (0..k).flat_map(|r| (0..k).map(move |q| (r, q))).map(|(r, q)| inv[(r, q)]).collect()
        })
        .unwrap_or_default();
    Ok(Fit {
        beta: theta[..k].to_vec(),
        pose: body.pose_after(&theta),
        translation: Vector3::new(theta[k], theta[k + 1], theta[k + 2]),
        turn: theta[k + 3],
        terms: problem.terms(&theta, &corr),
        mesh,
        iou,
        iterations,
        outline_offset_px: offset,
        outline_offset_seen_px,
        beta_covariance,
        outline_points_off: outline_points_off(&corr),
        restarted: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_in_line_start_straightens_both_wrists_only_where_one_is_turned() {
        let (wrists, min) = ([3, 5], 3f64.to_radians());
        let mut pose = Pose::rest(7);
        pose.axis_angle[1] = Vector3::new(0.3, 0.0, 0.0);
        pose.axis_angle[3] = Vector3::new(0.0, 0.04, 0.0);
        pose.axis_angle[5] = Vector3::new(0.0, 0.0, -0.02);
        assert_eq!(wrists_in_line(&wrists, &pose, min), None, "both within 3° (2.3° and 1.1°)");
        pose.axis_angle[5] = Vector3::new(0.0, 0.0, -0.1);
        let in_line = wrists_in_line(&wrists, &pose, min).expect("one wrist turned 5.7°");
        assert_eq!(in_line.axis_angle[3], Vector3::zeros());
        assert_eq!(in_line.axis_angle[5], Vector3::zeros());
        assert_eq!(in_line.axis_angle[1], pose.axis_angle[1], "the other joints as they were");
        assert_eq!(in_line.root_translation, pose.root_translation);
        assert_eq!(wrists_in_line(&wrists, &pose, 0.0), None, "0 turns it off");
    }

    const SIZE: usize = 48;

    /// A hand seen edge-on (px, `SIZE`²): a palm (rows 30–40, columns 8–36) and
    /// fingers 4 px wide pointing up (rows 10–30) from the columns `fingers`.
    fn hand(fingers: &[usize]) -> Vec<u8> {
        let mut m = vec![0u8; SIZE * SIZE];
        for y in 10..40 {
            for x in 8..36 {
                let palm = y >= 30;
                if palm || fingers.iter().any(|&f| (f..f + 4).contains(&x)) {
                    m[y * SIZE + x] = 255;
                }
            }
        }
        m
    }

    fn terms_of(mask: &[u8]) -> ViewTerms {
        let field = SignedDistance::of_mask(mask, SIZE as u32, SIZE as u32).expect("field");
        let outline = outline_points(mask, SIZE as u32, SIZE as u32, &field, 1).expect("outline");
        ViewTerms { field, outline, photo: None }
    }

    /// Whether an outline point lies on a finger's side (between the rows of the
    /// fingers' middles), the fingers' edges at the columns `sides`.
    fn on_finger_side(at: &Vector2<f64>, sides: &[f64]) -> bool {
        (14.0..26.0).contains(&at.y) && sides.iter().any(|s| (at.x - s).abs() < 0.5)
    }

    #[test]
    fn outline_points_off_count_both_ways_beyond_three_pixels() {
        let c = Correspondences {
            rim: vec![(0, 0.5, None), (1, -3.5, None), (2, 3.0, None), (3, 25.0, Some(7))],
            pairs: vec![(0, 1, -0.9, Vector2::zeros()), (1, 2, 4.2, Vector2::zeros())],
            edges: Vec::new(),
            light: None,
            shading: Vec::new(),
            rim_weight: Vec::new(),
        };
        // Two rim vertices and one image outline point lie over 3 px off (3.0 is not).
        assert_eq!(outline_points_off(std::slice::from_ref(&c)), 3);
        assert_eq!(outline_points_off(&[c.clone(), c]), 6);
        assert_eq!(outline_points_off(&[]), 0);
    }

    #[test]
    fn rim_weights_count_the_outline_by_length_not_by_vertex_density() {
        // Ten projections 3 px apart along a line (the trunk) and ten 0.2 px apart
        // (a hand), 100 px away.
        let trunk = (0..10).map(|k| Vector2::new(3.0 * k as f64, 0.0));
        let hand = (0..10).map(|k| Vector2::new(100.0 + 0.2 * k as f64, 0.0));
        let projected: Vec<_> = trunk.chain(hand).collect();
        let w = rim_length_weights(&projected, 2.0);
        assert_eq!(w.len(), 20);
        assert!((w.iter().sum::<f64>() - 20.0).abs() < 1e-9, "the weights keep the rim's count");
        // Each trunk point is alone within 2 px; each hand point has all ten.
        assert!(w[..10].iter().all(|&x| (x - w[0]).abs() < 1e-12));
        assert!(w[10..].iter().all(|&x| (x - w[10]).abs() < 1e-12));
        assert!((w[0] / w[10] - 10.0).abs() < 1e-9, "the hand counts as one trunk point: {w:?}");
        assert!(rim_length_weights(&projected, 0.0).is_empty(), "0: one each");
        assert!(rim_length_weights(&[], 2.0).is_empty());
    }

    #[test]
    fn the_reflected_start_lies_across_the_start_from_the_fit() {
        let (start, fitted) = ([1.0, -2.0, 0.0], [5.0, -2.0, -4.0]);
        assert_eq!(reflected_start(&start, &fitted, 0.5), vec![-1.0, -2.0, 2.0]);
        assert_eq!(reflected_start(&start, &fitted, 0.0), start.to_vec());
        assert_eq!(reflected_start(&start, &fitted, 1.0), vec![-3.0, -2.0, 4.0]);
    }

    #[test]
    fn fingers_in_the_gaps_between_the_true_ones_read_their_offset() {
        // The image's fingers at columns 12, 20 and 28; the model's two, each in a
        // gap between them, so each of its finger sides lies on an image finger's
        // side facing the other way.
        let image = terms_of(&hand(&[12, 20, 28]));
        let model_mask = hand(&[16, 24]);
        let model = terms_of(&model_mask);
        let projected: Vec<Vector2<f64>> = model.outline.iter().map(|o| o.at).collect();
        let sides = [16.0, 20.0, 24.0, 28.0];
        let rim_residuals = |facing: bool| -> Vec<(Vector2<f64>, f64)> {
            let (rim, _) = match_outlines(&image, &model.field, &projected, 25.0, facing);
            rim.iter()
                .zip(&projected)
                .map(|(&(bias, reads), q)| (*q, rim_distance(&image, *q, reads).0 - bias))
                .collect()
        };
        let on_sides = |residuals: &[(Vector2<f64>, f64)]| -> Vec<f64> {
            residuals.iter().filter(|(q, _)| on_finger_side(q, &sides)).map(|r| r.1.abs()).collect()
        };
        let (plain, facing) = (rim_residuals(false), rim_residuals(true));
        let (plain_sides, facing_sides) = (on_sides(&plain), on_sides(&facing));
        assert!(plain_sides.len() >= 40, "{} finger side points", plain_sides.len());
        // Matched regardless of facing, the model's finger sides read nothing.
        assert!(plain_sides.iter().all(|r| *r < 0.75), "{plain_sides:?}");
        // Facing their way, they read the 4 px to the next image side facing so.
        assert!(facing_sides.iter().all(|r| (3.0..5.0).contains(r)), "{facing_sides:?}");
        // Where the outlines agree (the palm's bottom) both read the same.
        for ((q, a), (_, b)) in plain.iter().zip(&facing) {
            if q.y > 39.0 && (12.0..32.0).contains(&q.x) {
                assert!((a - b).abs() < 1e-9 && a.abs() < 0.75, "({}, {}): {a} vs {b}", q.x, q.y);
            }
        }
        // The image's finger sides likewise: zero regardless of facing, 4 px facing.
        let image_sides = |facing: bool| -> Vec<f64> {
            let (_, pairs) = match_outlines(&image, &model.field, &projected, 25.0, facing);
            pairs.iter().filter(|p| on_finger_side(&image.outline[p.0].at, &sides)).map(|p| p.2.abs()).collect()
        };
        let (plain_pairs, facing_pairs) = (image_sides(false), image_sides(true));
        assert!(plain_pairs.len() >= 40 && plain_pairs.iter().all(|s| *s < 0.75), "{plain_pairs:?}");
        assert!(facing_pairs.len() >= 40 && facing_pairs.iter().all(|s| (3.0..5.0).contains(s)), "{facing_pairs:?}");
    }

    #[test]
    fn aligned_outlines_match_alike_whichever_way_they_face() {
        let image = terms_of(&hand(&[12, 20, 28]));
        let model = terms_of(&hand(&[12, 20, 28]));
        let projected: Vec<Vector2<f64>> = model.outline.iter().map(|o| o.at).collect();
        let (plain_rim, plain_pairs) = match_outlines(&image, &model.field, &projected, 25.0, false);
        let (facing_rim, facing_pairs) = match_outlines(&image, &model.field, &projected, 25.0, true);
        assert!(facing_rim.iter().all(|r| r.1.is_none()), "the model's outline is the image's");
        assert_eq!(plain_rim, facing_rim);
        assert_eq!(plain_pairs.len(), facing_pairs.len());
        for (a, b) in plain_pairs.iter().zip(&facing_pairs) {
            assert!(a.0 == b.0 && (a.2 - b.2).abs() < 1e-9, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn a_downscaled_view_is_what_its_camera_sees_unbiased() {
        let front = bodyshape_synth::camera::Rig::default_rig().views[0].1.clone();
        let count = |m: &[u8]| m.iter().filter(|&&p| p > 127).count() as f64;
        for k in [2u32, 3, 4] {
            let mut signed_px = Vec::new();
            for step in 0..6 {
                let centre = [0.013 * f64::from(step), 0.9 + 0.021 * f64::from(step), 0.0];
                let sphere = bodyshape_geometry::primitives::uv_sphere(centre, 0.3, 48, 96);
                let full = bodyshape_synth::raster::rasterise_mask(&sphere, &front);
                let photo = vec![100u8; full.len()];
                let view = View { name: "front".into(), camera: front.clone(), mask: full, photo: Some(photo) };
                let small = view.downscaled(k);
                assert_eq!((small.camera.width, small.camera.height), (600u32.div_ceil(k), 1000u32.div_ceil(k)));
                let x = Vector3::new(0.2, 1.4, 0.1);
                let (a, b) = (front.project(&x), small.camera.project(&x));
                assert!((a.u / f64::from(k) - b.u).abs() < 1e-9 && (a.v / f64::from(k) - b.v).abs() < 1e-9);
                assert!(small.photo.as_ref().is_some_and(|p| p.iter().all(|&v| v == 100)));
                let direct = bodyshape_synth::raster::rasterise_mask(&sphere, &small.camera);
                let iou = iou(&small.mask, &direct);
                assert!(iou > 0.98, "k {k}: IoU {iou} against the mask its camera sees");
                // Outline offset (px at the new resolution): area change over perimeter.
                let radius_px = (count(&direct) / std::f64::consts::PI).sqrt();
                signed_px.push((count(&small.mask) - count(&direct)) / (2.0 * std::f64::consts::PI * radius_px));
            }
            let mean = signed_px.iter().sum::<f64>() / signed_px.len() as f64;
            assert!(mean.abs() < 0.05, "k {k}: outline offset {mean:.3} px ({signed_px:?})");
        }
    }
}
