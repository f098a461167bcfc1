//! Histograms of shape contexts (Belongie et al. 2002, as Sigal et al. 2007 use them):
//! for each sampled contour point a log-polar histogram of where the other points
//! lie, radii divided by the mean pairwise distance (scale invariant, translation
//! invariant by construction); each context is assigned to its nearest codeword of a
//! k-means codebook learned on training silhouettes, giving one normalised
//! histogram per view.

use rand::{Rng, SeedableRng};

/// Radial bins (log-spaced over [1/8, 2] × mean distance) and angular bins.
pub const RADIAL_BINS: usize = 5;
pub const ANGULAR_BINS: usize = 12;
/// Length of one shape context.
pub const CONTEXT_LEN: usize = RADIAL_BINS * ANGULAR_BINS;

/// Shape contexts `[N][CONTEXT_LEN]` of contour points `[N]` (each normalised to sum 1).
pub fn shape_contexts(points: &[(f64, f64)]) -> Vec<[f32; CONTEXT_LEN]> {
    let n = points.len();
    if n < 2 {
        return Vec::new();
    }
    let mut mean = 0.0;
    for a in points {
        for b in points {
            mean += ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
        }
    }
    mean /= (n * (n - 1)) as f64;
    let (r_lo, r_hi) = ((0.125f64).ln(), (2.0f64).ln());
    points
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let mut h = [0.0f32; CONTEXT_LEN];
            let mut count = 0.0f32;
            for (j, b) in points.iter().enumerate() {
                if i == j {
                    continue;
                }
                let (dx, dy) = (b.0 - a.0, b.1 - a.1);
                let r = ((dx * dx + dy * dy).sqrt() / mean.max(1e-12)).max(1e-12).ln();
                let rb = (((r - r_lo) / (r_hi - r_lo)) * RADIAL_BINS as f64).floor();
                if !(0.0..RADIAL_BINS as f64).contains(&rb) {
                    continue;
                }
                let theta = dy.atan2(dx) + std::f64::consts::PI;
                let tb = ((theta / (2.0 * std::f64::consts::PI)) * ANGULAR_BINS as f64)
                    .floor()
                    .min(ANGULAR_BINS as f64 - 1.0);
                h[rb as usize * ANGULAR_BINS + tb as usize] += 1.0;
                count += 1.0;
            }
            if count > 0.0 {
                for x in &mut h {
                    *x /= count;
                }
            }
            h
        })
        .collect()
}

/// A k-means codebook of shape contexts.
#[derive(Clone, Debug, PartialEq)]
pub struct Codebook {
    pub centres: Vec<[f32; CONTEXT_LEN]>,
}

fn distance2(a: &[f32; CONTEXT_LEN], b: &[f32; CONTEXT_LEN]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

impl Codebook {
    /// Lloyd's k-means with k-means++ seeding (seeded), `iterations` rounds.
    pub fn fit(contexts: &[[f32; CONTEXT_LEN]], k: usize, iterations: usize, seed: u64) -> Self {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let k = k.min(contexts.len()).max(1);
        let mut centres: Vec<[f32; CONTEXT_LEN]> = Vec::with_capacity(k);
        if contexts.is_empty() {
            return Self { centres: vec![[0.0; CONTEXT_LEN]] };
        }
        centres.push(contexts[rng.random_range(0..contexts.len())]);
        let mut d2: Vec<f32> = contexts.iter().map(|c| distance2(c, &centres[0])).collect();
        while centres.len() < k {
            let total: f32 = d2.iter().sum();
            let mut pick = rng.random::<f32>() * total;
            let mut chosen = contexts.len() - 1;
            for (i, &d) in d2.iter().enumerate() {
                if pick <= d {
                    chosen = i;
                    break;
                }
                pick -= d;
            }
            centres.push(contexts[chosen]);
            let last = centres.len() - 1;
            for (d, c) in d2.iter_mut().zip(contexts) {
                *d = d.min(distance2(c, &centres[last]));
            }
        }
        let mut book = Self { centres };
        for _ in 0..iterations {
            let mut sums = vec![[0.0f32; CONTEXT_LEN]; k];
            let mut counts = vec![0usize; k];
            for c in contexts {
                let j = book.nearest(c);
                counts[j] += 1;
                for (s, x) in sums[j].iter_mut().zip(c) {
                    *s += x;
                }
            }
            for j in 0..k {
                if counts[j] > 0 {
                    for s in &mut sums[j] {
                        *s /= counts[j] as f32;
                    }
                    book.centres[j] = sums[j];
                }
            }
        }
        book
    }

    /// Index of the nearest codeword.
    pub fn nearest(&self, c: &[f32; CONTEXT_LEN]) -> usize {
        let mut best = (0, f32::INFINITY);
        for (j, m) in self.centres.iter().enumerate() {
            let d = distance2(c, m);
            if d < best.1 {
                best = (j, d);
            }
        }
        best.0
    }

    /// The normalised histogram `[K]` of codeword assignments of a contour's contexts.
    pub fn histogram(&self, contexts: &[[f32; CONTEXT_LEN]]) -> Vec<f32> {
        let mut h = vec![0.0f32; self.centres.len()];
        for c in contexts {
            h[self.nearest(c)] += 1.0;
        }
        let n = contexts.len().max(1) as f32;
        h.iter_mut().for_each(|x| *x /= n);
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contour::{outer_contour, resample};

    fn blob(dx: u32) -> Vec<u8> {
        // An L-shaped silhouette, shifted right by dx pixels.
        (0..300 * 300)
            .map(|k| {
                let (i, j) = (k % 300, k / 300);
                let inside = (i >= 50 + dx && i < 90 + dx && (40..240).contains(&j))
                    || (i >= 50 + dx && i < 170 + dx && (200..240).contains(&j));
                if inside { 255 } else { 0 }
            })
            .collect()
    }

    #[test]
    fn shifted_silhouette_gives_the_same_histogram() {
        let contexts = |m: &[u8]| shape_contexts(&resample(&outer_contour(m, 300, 300).expect("body"), 100));
        let a = contexts(&blob(0));
        let b = contexts(&blob(37));
        let book = Codebook::fit(&a, 16, 10, 7);
        assert_eq!(book.histogram(&a), book.histogram(&b));
        // A different shape gives a different histogram.
        let square: Vec<u8> = (0..300 * 300)
            .map(|k| if (100..200).contains(&(k % 300)) && (100..200).contains(&(k / 300)) { 255 } else { 0 })
            .collect();
        let c = contexts(&square);
        assert_ne!(book.histogram(&a), book.histogram(&c));
        assert!((book.histogram(&a).iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn kmeans_separates_two_clusters() {
        let mut data = Vec::new();
        for i in 0..20 {
            let mut a = [0.0f32; CONTEXT_LEN];
            a[0] = 1.0 + (i as f32) * 1e-3;
            let mut b = [0.0f32; CONTEXT_LEN];
            b[1] = 1.0 - (i as f32) * 1e-3;
            data.push(a);
            data.push(b);
        }
        let book = Codebook::fit(&data, 2, 5, 1);
        assert_ne!(book.nearest(&data[0]), book.nearest(&data[1]));
        assert_eq!(book.nearest(&data[0]), book.nearest(&data[2]));
    }
}
