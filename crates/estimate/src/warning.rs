//! What an estimate tells its user beside the numbers: one variant per kind of
//! notice, its fields the values it reports. `Display` gives the sentence written to
//! `result.json`'s `warnings` and stderr; code branches on the variant, never on the
//! text.

use std::fmt;

/// How uncalibrated cameras' tilt was set (`--camera-tilt`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraTilt {
    /// Searched ([`crate::tilt::searched_tilts`]).
    Auto,
    /// Given: looking down by this much (rad; negative: up).
    Down(f64),
}

impl CameraTilt {
    /// `auto` or degrees down (within ±45), as `--camera-tilt` takes it.
    pub fn parse(text: &str) -> Result<Self, String> {
        if text.eq_ignore_ascii_case("auto") {
            return Ok(Self::Auto);
        }
        match text.parse::<f64>() {
            Ok(deg) if deg.is_finite() && deg.abs() <= 45.0 => Ok(Self::Down(deg.to_radians())),
            _ => Err(format!("'{text}': give `auto` or the tilt down in degrees, within ±45 (negative: looking up)")),
        }
    }

    /// How the estimated cameras' tilt was chosen, in words.
    fn said(self) -> String {
        match self {
            Self::Auto => "their tilt searched".to_string(),
            Self::Down(0.0) => "level".to_string(),
            Self::Down(t) => format!("tilted {:.1}° down (--camera-tilt)", t.to_degrees()),
        }
    }
}

/// A notice about an estimate: how its inputs were read, what was assumed, what to
/// check.
#[derive(Clone, Debug, PartialEq)]
pub enum Warning {
    /// How a mask file's pixels were read and what was left out around the person
    /// (the picture's name, then the notes).
    MaskRead { picture: String, notes: String },
    /// A photo without a plate: the person was found and segmented automatically
    /// (`people`: how many the detector found; `method`: whose outline was taken).
    SegmentedAutomatically { picture: String, view: String, people: usize, method: crate::people::MaskMethod },
    /// Background subtraction joined low-contrast pixels to a person cut apart.
    PlateJoined { picture: String, view: String, join: u8, threshold: u8, note: Option<String> },
    /// `--photo-terms` given for a view that is a mask.
    PhotoTermsOnMask { picture: String },
    /// No camera file: the default rig of CONVENTIONS.md was assumed.
    DefaultRigAssumed,
    /// A tilt was given for the default rig, which takes its cameras as they are.
    TiltUnused { tilt_rad: f64 },
    /// Cameras estimated from a given focal length and the person's height.
    CamerasFromFocal { focal_px: f64, height_m: f64, tilt: CameraTilt },
    /// Cameras estimated from a picture's EXIF focal length and the person's height.
    CamerasFromExif { picture: String, focal_px: f64, height_m: f64, tilt: CameraTilt },
    /// The uncalibrated side picture reads better as the body's right side.
    SideShowsRight { assumed_iou: f64, opposite_iou: f64 },
    /// A calibrated side picture reads much better from the other side of the body.
    SideMisplaced { cameras: String, given_iou: f64, opposite_iou: f64 },
    /// The uncalibrated side picture was fitted from both sides and the better kept.
    SideFittedBothSides { worse_iou: f64, better_iou: f64, at_plus_x: bool },
    /// The tilt search moved the side camera to the other side.
    SideReadAfterTiltSearch { at_plus_x: bool },
    /// What the tilt search found: each view's tilt down (rad), its IoU and the
    /// level cameras' (NaN where a level camera could not be placed).
    TiltSearched { fits: usize, tilts: Vec<(String, f64)>, iou: f64, level_iou: f64 },
    /// Estimated cameras placed again from the body fitted to both views.
    CamerasPlacedAgain { moved_m: f64 },
    /// A view regressed as another trained view.
    RegressedAs { view: String, role: String },
    /// A trained view whose camera stands too far round joined the refinement only.
    TrainedViewRefinedOnly { view: String, degrees: f64 },
    /// A view the regressors were not trained on joined the refinement only.
    OtherViewRefinedOnly { view: String },
    /// A camera far from where the regressor learned that view.
    OffRig { view: String, degrees: f64 },
    /// The masks' outline offset taken out of the measurements (px; + outside).
    MaskOffset { offset_px: f64 },
    /// `--height-m` was given but the regressor file has no stature model.
    NoStatureModel,
    /// What measuring the body said.
    Measurement(String),
    /// No β covariance: no mass uncertainty.
    NoShapeUncertainty,
    /// The fitted silhouette matches a mask poorly (under 0.95).
    PoorMatch { view: String, iou: f64 },
    /// A camera of the camera file cannot see where a person stands.
    CameraMayBeWrong { view: String, problem: String },
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::MaskRead { picture, notes } => write!(f, "{picture}: {notes}"),
            Self::SegmentedAutomatically { picture, view, people, method } => write!(
                f,
                "{picture} is a photo: the person was found and segmented automatically ({people} {} found; the outline {}); check mask_{view}.png, or give a background plate with --{view}-bg",
                if *people == 1 { "person" } else { "people" },
                match method {
                    crate::people::MaskMethod::Flood =>
                        "of the background flooded from the border, which the network's mask confirmed",
                    crate::people::MaskMethod::Network => "the network's",
                }
            ),
            Self::PlateJoined { picture, view, join, threshold, note } => write!(
                f,
                "{picture}: the person's colour comes close to the plate's in places, which cut the mask apart; pixels differing by more than {join} grey levels (not {threshold}) were joined to the person (a shadow the person casts joins it too: check mask_{view}.png){}",
                note.as_ref().map_or(String::new(), |n| format!("; {n}"))
            ),
            Self::PhotoTermsOnMask { picture } => {
                write!(f, "--photo-terms: {picture} is a mask, not a photo; its view is fitted by its silhouette alone")
            }
            Self::DefaultRigAssumed => write!(f, "no --cameras given: assumed the default rig of CONVENTIONS.md"),
            Self::TiltUnused { tilt_rad } => write!(
                f,
                "--camera-tilt {:.1} was not used: without --focal-px, an EXIF focal length or a camera file the default rig's cameras are taken as they are",
                tilt_rad.to_degrees()
            ),
            Self::CamerasFromFocal { focal_px, height_m, tilt } => write!(
                f,
                "cameras estimated from --focal-px {focal_px} and --height-m {height_m}: the principal point at the image centre, {}, placed so the person spans their height",
                tilt.said()
            ),
            Self::CamerasFromExif { picture, focal_px, height_m, tilt } => write!(
                f,
                "cameras estimated from the EXIF focal length of {picture} ({focal_px:.0} px) and --height-m {height_m}: the principal point at the image centre, {}",
                tilt.said()
            ),
            Self::SideShowsRight { assumed_iou, opposite_iou } => write!(
                f,
                "the side picture shows the body's right side, not the left one the uncalibrated rig assumes (the regressor's start fits the masks with IoU {opposite_iou:.2} read so, {assumed_iou:.2} read as the left): its camera was taken at −x"
            ),
            Self::SideMisplaced { cameras, given_iou, opposite_iou } => write!(
                f,
                "{cameras}: the side picture reads much better seen from the other side of the body (the regressor's start fits the masks with IoU {opposite_iou:.2} so, {given_iou:.2} from the camera file's side camera): check that camera's position and rotation"
            ),
            Self::SideFittedBothSides { worse_iou, better_iou, at_plus_x } => write!(
                f,
                "the side picture was fitted from both sides of the body (the fit read {worse_iou:.2} from one, {better_iou:.2} from the other): its camera was taken at {}x",
                if *at_plus_x { "+" } else { "−" }
            ),
            Self::SideReadAfterTiltSearch { at_plus_x } => {
                let (seen, level, sign) = if *at_plus_x { ("left", "right", "+") } else { ("right", "left", "−") };
                write!(
                    f,
                    "the side picture was read from the body's {seen} side at the searched tilt (with level cameras the regressor's start read it from the {level}): its camera was taken at {sign}x"
                )
            }
            Self::TiltSearched { fits, tilts, iou, level_iou } => {
                let tilts: Vec<String> = tilts.iter().map(|(v, t)| format!("{v} {:.1}°", t.to_degrees())).collect();
                let level = if level_iou.is_finite() {
                    format!("{level_iou:.3} level")
                } else {
                    "none level: a level camera could not be placed".to_string()
                };
                write!(
                    f,
                    "the estimated cameras' tilt was searched ({fits} rough fits): {} down fitted best (IoU {iou:.3} there at reduced resolution, {level}; --camera-tilt fixes one tilt for every view)",
                    tilts.join(", ")
                )
            }
            Self::CamerasPlacedAgain { moved_m } => write!(
                f,
                "the estimated cameras were placed again from the body fitted to both views (moved up to {:.0} mm) and the body fitted again",
                moved_m * 1e3
            ),
            Self::RegressedAs { view, role } => write!(
                f,
                "the {view} view was regressed as the {role} view (its camera sees the body as that one does)"
            ),
            Self::TrainedViewRefinedOnly { view, degrees } => write!(
                f,
                "the {view} camera sees the body {degrees:.0}° round (about the vertical) from where the regressors' {view} view was trained: the {view} view joined the refinement only"
            ),
            Self::OtherViewRefinedOnly { view } => write!(
                f,
                "the {view} view joined the refinement only: the regressors were trained on front and side views"
            ),
            Self::OffRig { view, degrees } => write!(
                f,
                "the {view} camera looks at the body from {degrees:.0}° away (about the vertical) from where the regressor was trained to see that view; its start may be poor"
            ),
            Self::MaskOffset { offset_px } => {
                let d = *offset_px;
                write!(
                    f,
                    "the masks' outlines lie {:.2} px {} the fitted body's (taken out of the measurements; --mask-offset off keeps them as they are): {}",
                    d.abs(),
                    if d > 0.0 { "outside" } else { "inside" },
                    if d > 0.0 {
                        "as from a renderer that marks every pixel a triangle touches (OpenCV's fillPoly) or a segmenter that over-segments"
                    } else {
                        "as from a segmenter that under-segments, or masks that lost thin parts such as fingers (then rerun with --mask-offset off)"
                    }
                )
            }
            Self::NoStatureModel => {
                write!(f, "the regressor file has no stature model: --height-m used as a feature only")
            }
            Self::Measurement(text) => write!(f, "{text}"),
            Self::NoShapeUncertainty => {
                write!(f, "no shape uncertainty (regression only, or a singular fit): mass_sd_kg is absent")
            }
            Self::PoorMatch { view, iou } => {
                write!(f, "the fitted silhouette matches the {view} mask poorly (IoU {iou:.3})")
            }
            Self::CameraMayBeWrong { view, problem } => {
                write!(f, "camera '{view}' of the camera file may be wrong: {problem}")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tilt_is_auto_or_degrees_within_45() {
        assert_eq!(CameraTilt::parse("AUTO"), Ok(CameraTilt::Auto));
        assert_eq!(CameraTilt::parse("7"), Ok(CameraTilt::Down(7f64.to_radians())));
        assert!(CameraTilt::parse("46").is_err());
        assert!(CameraTilt::parse("nan").is_err());
    }

    #[test]
    fn warnings_say_their_values() {
        let w = Warning::TiltSearched {
            fits: 5,
            tilts: vec![("front".into(), 7f64.to_radians()), ("side".into(), 2f64.to_radians())],
            iou: 0.9712,
            level_iou: f64::NAN,
        };
        let text = w.to_string();
        assert!(text.contains("(5 rough fits): front 7.0°, side 2.0° down"), "{text}");
        assert!(text.contains("none level"), "{text}");
        let side = Warning::SideFittedBothSides { worse_iou: 0.8, better_iou: 0.95, at_plus_x: false };
        assert!(side.to_string().ends_with("taken at −x"));
    }
}
