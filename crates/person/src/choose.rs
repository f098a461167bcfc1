//! Which person in a photo a fit should use: among those whose whole body is in the
//! picture, the tallest in pixels, unless two are nearly as tall.

use crate::Person;
use crate::landmarks::index::*;

/// Two people whose pixel heights differ by less than this fraction are too close to
/// call.
pub const AMBIGUOUS_HEIGHT_RATIO: f32 = 0.05;
/// A keypoint counts as in the picture when its presence is at least this.
pub const MIN_PRESENCE: f32 = 0.5;

const HEAD: [usize; 5] = [NOSE, LEFT_EYE, RIGHT_EYE, LEFT_EAR, RIGHT_EAR];
const FEET: [usize; 6] = [LEFT_ANKLE, RIGHT_ANKLE, LEFT_HEEL, RIGHT_HEEL, LEFT_FOOT, RIGHT_FOOT];

/// Why no person could be chosen. People are numbered from 1, left to right by the
/// midpoint of their hips ([`numbered`]).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PersonError {
    #[error("no person found")]
    NoPerson,
    #[error(
        "{found} {} found, but nobody is whole in the picture (head and both feet inside it)",
        if *found == 1 { "person" } else { "people" }
    )]
    NobodyWhole { found: usize },
    #[error(
        "people {first} and {second} are about as tall in the picture ({first_px:.0} and {second_px:.0} px, under 5% apart): choose one by its number with --person N"
    )]
    Ambiguous { first: usize, second: usize, first_px: f32, second_px: f32 },
    #[error("person {n} is not whole in the picture (head and both feet must be inside it)")]
    NotWhole { n: usize },
    #[error("there is no person {n}: {found} found")]
    OutOfRange { n: usize, found: usize },
    #[error(
        "the person is not upright (hips to shoulders {degrees:.0}° from vertical): lying down or bent over, they cannot be measured; stand upright facing the camera"
    )]
    NotUpright { degrees: f32 },
}

/// A torso leaning further than this from vertical (degrees) is not standing.
pub const MAX_TORSO_LEAN_DEG: f32 = 45.0;

/// How far the line from the hips' midpoint to the shoulders' midpoint leans from
/// straight up in the picture (degrees, 0 upright, 180 upside down).
pub fn torso_lean_deg(p: &Person) -> f32 {
    let k = &p.keypoints;
    let mid = |a: usize, b: usize| [(k[a].x + k[b].x) / 2.0, (k[a].y + k[b].y) / 2.0];
    let (hips, shoulders) = (mid(LEFT_HIP, RIGHT_HIP), mid(LEFT_SHOULDER, RIGHT_SHOULDER));
    let (dx, up) = (shoulders[0] - hips[0], hips[1] - shoulders[1]);
    dx.abs().atan2(up).to_degrees()
}

/// The order people are numbered in: left to right by their hips' midpoint. Returns
/// indices into `people`.
pub fn numbered(people: &[Person]) -> Vec<usize> {
    let hips_x = |p: &Person| (p.keypoints[LEFT_HIP].x + p.keypoints[RIGHT_HIP].x) / 2.0;
    let mut order: Vec<usize> = (0..people.len()).collect();
    order.sort_by(|&a, &b| hips_x(&people[a]).total_cmp(&hips_x(&people[b])));
    order
}

fn inside(p: &Person, i: usize, w: usize, h: usize) -> bool {
    let k = &p.keypoints[i];
    let slack = KEYPOINT_SLACK * pixel_height(p).max(0.0);
    k.presence >= MIN_PRESENCE && k.x >= -slack && k.y >= -slack && k.x < w as f32 + slack && k.y < h as f32 + slack
}

/// A keypoint this fraction of the person's pixel height outside the picture still
/// counts as inside: the network places a toe that touches the border that far off.
/// A body the border really cuts is caught by its mask ([`MAX_BORDER_SHARE`]).
pub const KEYPOINT_SLACK: f32 = 0.02;

/// A person whose mask covers more border pixels than this fraction of their pixel
/// height is cut off by the border. A body cut at the knees or down one side covers
/// 10–40% of its height there; a foot that only reaches the bottom row, ~2%.
pub const MAX_BORDER_SHARE: f32 = 0.05;

/// Pixels of the picture's outermost rows and columns that `p`'s mask covers
/// (the network's mask sampled there; it also extends a body the border cuts off).
pub fn border_pixels(p: &Person, w: usize, h: usize) -> usize {
    let on = |x: usize, y: usize| p.mask.logit_at(x as f32 + 0.5, y as f32 + 0.5).is_some_and(|l| l > 0.0);
    let rows = (0..w).filter(|&x| on(x, 0)).count() + (0..w).filter(|&x| on(x, h - 1)).count();
    let cols = (0..h).filter(|&y| on(0, y)).count() + (0..h).filter(|&y| on(w - 1, y)).count();
    rows + cols
}

/// Whether `p`'s whole body is inside a `w × h` picture: a head point and, for each
/// foot, its ankle, heel and toes inside it, and the mask off its border (the
/// keypoints of a body cut off are guessed, often inside the picture).
pub fn is_whole(p: &Person, w: usize, h: usize) -> bool {
    let head = HEAD.iter().any(|&i| inside(p, i, w, h));
    let feet = FEET.iter().all(|&i| inside(p, i, w, h));
    head && feet && (border_pixels(p, w, h) as f32) <= MAX_BORDER_SHARE * pixel_height(p)
}

/// Head to feet in pixels: the lowest foot point below the highest head point.
pub fn pixel_height(p: &Person) -> f32 {
    let top = HEAD.iter().map(|&i| p.keypoints[i].y).fold(f32::INFINITY, f32::min);
    let bottom = FEET.iter().map(|&i| p.keypoints[i].y).fold(f32::NEG_INFINITY, f32::max);
    bottom - top
}

/// The index into `people` of the person to fit. `requested`: a number as
/// [`numbered`] gives them (from 1), or `None` for the tallest whole person.
pub fn choose_person(people: &[Person], w: usize, h: usize, requested: Option<usize>) -> Result<usize, PersonError> {
    if people.is_empty() {
        return Err(PersonError::NoPerson);
    }
    let order = numbered(people);
    if let Some(n) = requested {
        let i = *order.get(n.wrapping_sub(1)).ok_or(PersonError::OutOfRange { n, found: people.len() })?;
        return if !is_whole(&people[i], w, h) {
            Err(PersonError::NotWhole { n })
        } else {
            upright(&people[i]).map(|()| i)
        };
    }
    let mut whole: Vec<(usize, f32)> = order
        .iter()
        .enumerate()
        .filter(|(_, i)| is_whole(&people[**i], w, h))
        .map(|(n, &i)| (n + 1, pixel_height(&people[i])))
        .collect();
    whole.sort_by(|a, b| b.1.total_cmp(&a.1));
    let chosen = match whole.as_slice() {
        [] => Err(PersonError::NobodyWhole { found: people.len() }),
        [(n, _)] => Ok(order[n - 1]),
        [(n1, h1), (n2, h2), ..] => {
            if h1 - h2 < AMBIGUOUS_HEIGHT_RATIO * h1 {
                let (first, second) = ((*n1).min(*n2), (*n1).max(*n2));
                let (first_px, second_px) = if first == *n1 { (*h1, *h2) } else { (*h2, *h1) };
                Err(PersonError::Ambiguous { first, second, first_px, second_px })
            } else {
                Ok(order[n1 - 1])
            }
        }
    }?;
    upright(&people[chosen]).map(|()| chosen)
}

fn upright(p: &Person) -> Result<(), PersonError> {
    let degrees = torso_lean_deg(p);
    if degrees > MAX_TORSO_LEAN_DEG { Err(PersonError::NotUpright { degrees }) } else { Ok(()) }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::landmarks::{ALL_POINTS, CropMask, Keypoint, LANDMARK_SIDE};
    use crate::{Detection, Roi};

    /// A person standing upright at `x`, head at `top`, feet at `bottom` (photo px),
    /// whose mask is a box of the body's size.
    pub(crate) fn standing(x: f32, top: f32, bottom: f32) -> Person {
        let tall = bottom - top;
        let at =
            |dx: f32, frac: f32| Keypoint { x: x + dx, y: top + frac * tall, z: 0.0, visibility: 0.99, presence: 0.99 };
        let mut keypoints = vec![at(0.0, 0.5); ALL_POINTS];
        for i in HEAD {
            keypoints[i] = at(0.0, 0.03);
        }
        for i in FEET {
            keypoints[i] = at(if i % 2 == 1 { 0.05 * tall } else { -0.05 * tall }, 1.0);
        }
        keypoints[LEFT_SHOULDER] = at(0.12 * tall, 0.2);
        keypoints[RIGHT_SHOULDER] = at(-0.12 * tall, 0.2);
        keypoints[LEFT_HIP] = at(0.08 * tall, 0.5);
        keypoints[RIGHT_HIP] = at(-0.08 * tall, 0.5);
        let roi = Roi { center: [x, top + tall / 2.0], side: 1.25 * tall, rotation: 0.0 };
        let n = LANDMARK_SIDE;
        let logits = (0..n * n)
            .map(|i| {
                let (u, v) = ((i % n) as f32 / n as f32, (i / n) as f32 / n as f32);
                let inside = (u - 0.5).abs() < 0.1 && (v - 0.5).abs() < 0.4;
                if inside { 10.0 } else { -10.0 }
            })
            .collect();
        let detection =
            Detection { score: 0.9, center: [x, top], size: [0.2 * tall, 0.2 * tall], keypoints: [[x, top]; 4] };
        Person { detection, flag: 1.0, keypoints, mask: CropMask { logits, roi } }
    }

    #[test]
    fn the_tallest_whole_person_is_chosen_and_numbered_left_to_right() {
        let people = vec![standing(600.0, 100.0, 900.0), standing(200.0, 100.0, 700.0)];
        assert_eq!(choose_person(&people, 1000, 1000, None), Ok(0));
        assert_eq!(numbered(&people), vec![1, 0]);
        assert_eq!(choose_person(&people, 1000, 1000, Some(1)), Ok(1));
        assert_eq!(choose_person(&people, 1000, 1000, Some(3)), Err(PersonError::OutOfRange { n: 3, found: 2 }));
    }

    #[test]
    fn one_person_found_twice_is_one_person() {
        let (a, nearly) = (standing(500.0, 100.0, 900.0), standing(505.0, 103.0, 902.0));
        assert!(crate::same_person(&a, &nearly));
        assert!(!crate::same_person(&a, &standing(620.0, 100.0, 900.0)), "side by side are two");
    }

    #[test]
    fn two_people_as_tall_ask_for_a_number() {
        let people = vec![standing(700.0, 100.0, 900.0), standing(250.0, 110.0, 890.0)];
        let err = choose_person(&people, 1000, 1000, None).expect_err("ambiguous");
        assert!(matches!(err, PersonError::Ambiguous { first: 1, second: 2, .. }), "{err:?}");
        assert!(err.to_string().contains("--person N"), "{err}");
        assert_eq!(choose_person(&people, 1000, 1000, Some(2)), Ok(0));
    }

    #[test]
    fn a_person_cut_off_by_the_border_is_not_whole() {
        // Feet below the picture.
        let low = standing(500.0, 300.0, 1100.0);
        assert!(!is_whole(&low, 1000, 1000));
        // Feet inside, but the mask runs past the right border (cut at the side).
        let side = standing(960.0, 100.0, 900.0);
        assert!(border_pixels(&side, 1000, 1000) > 100);
        assert!(!is_whole(&side, 1000, 1000));
        assert_eq!(choose_person(&[side], 1000, 1000, None), Err(PersonError::NobodyWhole { found: 1 }));
        assert_eq!(choose_person(&[low], 1000, 1000, Some(1)), Err(PersonError::NotWhole { n: 1 }));
        assert_eq!(choose_person(&[], 1000, 1000, None), Err(PersonError::NoPerson));
    }

    #[test]
    fn a_person_lying_down_is_refused() {
        let mut p = standing(500.0, 100.0, 900.0);
        for k in &mut p.keypoints {
            // Turn the body 90° about the picture's centre: the torso runs sideways.
            let (x, y) = (k.x - 500.0, k.y - 500.0);
            (k.x, k.y) = (500.0 - y, 500.0 + x);
        }
        p.mask.roi.rotation = std::f32::consts::FRAC_PI_2;
        let lean = torso_lean_deg(&p);
        assert!((lean - 90.0).abs() < 1.0, "{lean}");
        assert!(matches!(choose_person(&[p], 1000, 1000, None), Err(PersonError::NotUpright { .. })));
    }
}
