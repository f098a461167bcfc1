//! Multi-output regressors from image features `[D]` to targets `[K]` (SCAPE β and
//! pose), all linear heads on a [`FeatureMap`]:
//!
//! - [`Method::Ridge`]: one head on `[1, z]` — ridge regression in closed form;
//! - [`Method::Kernel`]: one head on `[1, z, φ(u)]` — kernel ridge with an RBF kernel
//!   approximated by random Fourier features (plus the linear part);
//! - [`Method::Mixture`]: Sigal et al.'s mixture of experts — a [`Gate`] (Gaussian
//!   mixture by EM) over the principal coordinates, one kernel expert per component
//!   fitted with the gate's responsibilities as example weights, predictions blended
//!   by the gate's posterior.
//!
//! Heads predict standardised targets; hyper-parameters (σ, the two ridge weights)
//! are chosen on a held-back validation split, then the model is refitted on all
//! examples.

use crate::feature_map::FeatureMap;
use crate::gate::Gate;
use crate::linear::{self, NormalEquations};
use bodyshape_geometry::binio::{BinError, Reader, Writer, gunzip, gzip};
use faer::Mat;

/// Magic tag and version of a regressor file.
pub const MAGIC: &str = "BSREG";
pub const VERSION: u32 = 1;

/// Gate posterior `p(c | x)` from which an expert's own answer counts as likely in
/// [`Regressor::ambiguous_experts`]: where a second expert reaches it, the features
/// sit between two regimes and the blend may lie between their answers (17% of
/// validation cases for the two-view mixture).
pub const AMBIGUOUS_POSTERIOR: f64 = 0.2;

/// Which regressor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    Ridge,
    Kernel,
    Mixture,
}

impl Method {
    /// The name used on the command line and in the eval table.
    pub fn name(self) -> &'static str {
        match self {
            Method::Ridge => "ridge",
            Method::Kernel => "kernel",
            Method::Mixture => "moe",
        }
    }

    /// Parses [`Method::name`].
    pub fn parse(s: &str) -> Option<Self> {
        [Method::Ridge, Method::Kernel, Method::Mixture].into_iter().find(|m| m.name() == s)
    }
}

/// Training settings.
#[derive(Clone, Debug)]
pub struct FitOptions {
    /// Whitened principal coordinates the kernel and the gate see.
    pub principal: usize,
    /// Random Fourier features (kernel and mixture).
    pub fourier: usize,
    /// Bandwidths σ tried, as multiples of √principal (the typical distance of
    /// whitened points).
    pub sigma_factors: Vec<f64>,
    /// Ridge weights tried on the linear and on the kernel part.
    pub lambdas_linear: Vec<f64>,
    pub lambdas_kernel: Vec<f64>,
    /// Mixture components and the principal coordinates the gate uses.
    pub components: usize,
    pub gate_dims: usize,
    /// Fraction of the examples (the last ones) held back to choose hyper-parameters.
    pub validation: f64,
    /// Weight of each output in the validation error (standardised units); None: 1.
    pub output_weights: Option<Vec<f64>>,
    pub seed: u64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            principal: 48,
            fourier: 1000,
            sigma_factors: vec![1.0, 2.0, 4.0],
            lambdas_linear: vec![1.0, 10.0, 100.0],
            lambdas_kernel: vec![0.1, 1.0, 10.0, 100.0],
            components: 4,
            gate_dims: 8,
            validation: 0.15,
            output_weights: None,
            seed: 1,
        }
    }
}

/// A fitted regressor.
#[derive(Clone, Debug, PartialEq)]
pub struct Regressor {
    pub method: Method,
    pub map: FeatureMap,
    pub gate: Option<Gate>,
    /// One head per expert (one without a gate): weights `[F × K]` row-major.
    pub heads: Vec<Vec<f32>>,
    pub outputs: usize,
    /// Target standardisation `[K]`: `y = mean + scale · head`.
    pub target_mean: Vec<f64>,
    pub target_scale: Vec<f64>,
    /// The chosen ridge weights.
    pub lambda_linear: f64,
    pub lambda_kernel: f64,
    /// Free-form JSON the caller stores with the model (features, views, targets).
    pub info: String,
}

/// Why a regressor cannot be fitted or read.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    #[error("need at least 10 examples, all with the same number of features and outputs")]
    Shape,
    #[error("example {0} has a non-finite feature or target")]
    NonFinite(usize),
    #[error("the normal equations are singular for every ridge weight tried")]
    Singular,
    #[error("{0}")]
    Bin(#[from] BinError),
    #[error("not a gzip-compressed regressor: {0}")]
    Decompress(std::io::Error),
}

/// Per-output mean and scale of targets.
fn target_standardisation(y: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let (n, k) = (y.len() as f64, y[0].len());
    let mean: Vec<f64> = (0..k).map(|c| y.iter().map(|r| r[c]).sum::<f64>() / n).collect();
    let scale = (0..k)
        .map(|c| {
            let v = y.iter().map(|r| (r[c] - mean[c]).powi(2)).sum::<f64>() / n;
            if v > 1e-24 { v.sqrt() } else { 1.0 }
        })
        .collect();
    (mean, scale)
}

/// A candidate's heads and its weighted validation error.
struct Trial {
    map: FeatureMap,
    lambda_linear: f64,
    lambda_kernel: f64,
    error: f64,
}

/// Normal equations of every head: one, or one per gate component (weighted by
/// the responsibilities).
fn head_equations(f: &Mat<f64>, y: &Mat<f64>, resp: Option<&[Vec<f64>]>) -> Vec<NormalEquations> {
    match resp {
        None => vec![linear::normal_equations(f, y, None)],
        Some(r) => (0..r[0].len())
            .map(|c| {
                let w: Vec<f64> = r.iter().map(|ri| ri[c]).collect();
                linear::normal_equations(f, y, Some(&w))
            })
            .collect(),
    }
}

impl Regressor {
    /// Fits `method` on examples `x` `[N][D]`, targets `y` `[N][K]`.
    pub fn fit(method: Method, x: &[Vec<f32>], y: &[Vec<f64>], opts: &FitOptions) -> Result<Self, LearnError> {
        let n = x.len();
        let d = x.first().map_or(0, Vec::len);
        let k = y.first().map_or(0, Vec::len);
        if n < 10
            || y.len() != n
            || d == 0
            || k == 0
            || x.iter().any(|r| r.len() != d)
            || y.iter().any(|r| r.len() != k)
        {
            return Err(LearnError::Shape);
        }
        if let Some(i) = (0..n).find(|&i| x[i].iter().any(|v| !v.is_finite()) || y[i].iter().any(|v| !v.is_finite())) {
            return Err(LearnError::NonFinite(i));
        }
        let (target_mean, target_scale) = target_standardisation(y);
        let ys: Vec<Vec<f64>> = y
            .iter()
            .map(|r| r.iter().enumerate().map(|(c, v)| (v - target_mean[c]) / target_scale[c]).collect())
            .collect();
        let kernel = method != Method::Ridge;
        let base = FeatureMap::fit(x, if kernel { opts.principal } else { 0 });
        let gate = (method == Method::Mixture).then(|| {
            let u: Vec<Vec<f64>> = x.iter().map(|r| base.principal_coordinates(&base.standardise(r))).collect();
            Gate::fit(&u, opts.gate_dims.min(base.principal), opts.components, 40, opts.seed)
        });
        let posterior = |u: &[f64]| gate.as_ref().map(|g| g.posterior(&u[..g.dims]));
        let candidates: Vec<FeatureMap> = if kernel {
            let typical = (base.principal.max(1) as f64).sqrt();
            opts.sigma_factors.iter().map(|s| base.with_fourier(opts.fourier, s * typical, opts.seed)).collect()
        } else {
            vec![base.clone()]
        };
        let lambdas_kernel: &[f64] = if kernel { &opts.lambdas_kernel } else { &[0.0] };
        let weights = opts.output_weights.clone().unwrap_or_else(|| vec![1.0; k]);
        let split = ((n as f64) * (1.0 - opts.validation)).round().clamp(5.0, (n - 1) as f64) as usize;
        let mut best: Option<(Trial, Vec<NormalEquations>)> = None;
        for map in candidates {
            // Normal equations of the training and the validation split: additive, so
            // the final fit on every example is their sum.
            let (f_train, u_train) = linear::design(&map, &x[..split]);
            let resp_train: Option<Vec<Vec<f64>>> =
                gate.as_ref().map(|_| u_train.iter().filter_map(|u| posterior(u)).collect());
            let train_eq = head_equations(&f_train, &linear::targets(&ys[..split]), resp_train.as_deref());
            drop(f_train);
            let (f_val, u_val) = linear::design(&map, &x[split..]);
            let resp_val: Option<Vec<Vec<f64>>> =
                gate.as_ref().map(|_| u_val.iter().filter_map(|u| posterior(u)).collect());
            let y_val = linear::targets(&ys[split..]);
            let mut improved = None;
            for &ll in &opts.lambdas_linear {
                for &lk in lambdas_kernel {
                    let p = linear::penalty(&map, ll, lk);
                    let Some(heads) = train_eq.iter().map(|e| linear::solve(e, &p)).collect::<Option<Vec<_>>>() else {
                        continue;
                    };
                    // Blended validation predictions [N_val × K].
                    let mut pred = Mat::<f64>::zeros(f_val.nrows(), k);
                    for (h, w) in heads.iter().enumerate() {
                        let ph = &f_val * w;
                        for i in 0..pred.nrows() {
                            let g = resp_val.as_ref().map_or(1.0, |r| r[i][h]);
                            for c in 0..k {
                                pred[(i, c)] += g * ph[(i, c)];
                            }
                        }
                    }
                    let error: f64 = (0..pred.nrows())
                        .map(|i| (0..k).map(|c| weights[c] * (pred[(i, c)] - y_val[(i, c)]).powi(2)).sum::<f64>())
                        .sum();
                    let best_error = improved
                        .as_ref()
                        .map_or(best.as_ref().map_or(f64::INFINITY, |b| b.0.error), |t: &Trial| t.error);
                    if error < best_error {
                        improved = Some(Trial { map: map.clone(), lambda_linear: ll, lambda_kernel: lk, error });
                    }
                }
            }
            if let Some(trial) = improved {
                let val_eq = head_equations(&f_val, &linear::targets(&ys[split..]), resp_val.as_deref());
                let all_eq = train_eq.iter().zip(&val_eq).map(|(a, b)| a.sum(b)).collect();
                best = Some((trial, all_eq));
            }
        }
        let (best, equations) = best.ok_or(LearnError::Singular)?;
        // The chosen setting on every example.
        let p = linear::penalty(&best.map, best.lambda_linear, best.lambda_kernel);
        let heads = equations
            .iter()
            .map(|e| {
                linear::solve(e, &p).map(|w| {
                    (0..w.nrows())
                        .flat_map(|j| (0..w.ncols()).map(move |c| (j, c)))
                        .map(|(j, c)| w[(j, c)] as f32)
                        .collect()
                })
            })
            .collect::<Option<Vec<Vec<f32>>>>()
            .ok_or(LearnError::Singular)?;
        Ok(Self {
            method,
            map: best.map,
            gate,
            heads,
            outputs: k,
            target_mean,
            target_scale,
            lambda_linear: best.lambda_linear,
            lambda_kernel: best.lambda_kernel,
            info: String::new(),
        })
    }

    /// Linear least squares (a vanishing ridge weight, for a handful of well-posed
    /// inputs such as the height–mass baseline).
    pub fn least_squares(x: &[Vec<f32>], y: &[Vec<f64>]) -> Result<Self, LearnError> {
        Self::fit(
            Method::Ridge,
            x,
            y,
            &FitOptions { lambdas_linear: vec![1e-6], validation: 0.1, ..FitOptions::default() },
        )
    }

    /// Features `D` the regressor expects.
    pub fn inputs(&self) -> usize {
        self.map.inputs()
    }

    /// Prediction `[K]` for features `[D]`.
    pub fn predict(&self, x: &[f32]) -> Vec<f64> {
        let (row, u) = self.map.expand(x);
        let gate = self.gate.as_ref().map(|g| g.posterior(&u[..g.dims]));
        let mut out = vec![0.0; self.outputs];
        for (h, head) in self.heads.iter().enumerate() {
            let g = gate.as_ref().map_or(1.0, |p| p[h]);
            if g < 1e-6 {
                continue;
            }
            for (o, v) in out.iter_mut().zip(linear::apply(head, self.outputs, &row)) {
                *o += g * v;
            }
        }
        out.iter().enumerate().map(|(c, v)| self.target_mean[c] + self.target_scale[c] * v).collect()
    }

    /// Where the mixture is ambiguous — at least two experts with gate posterior
    /// `p(c | x) ≥ min_posterior` — each such expert's own prediction `[K]` with its
    /// posterior, most probable first; empty otherwise (and for ridge and kernel
    /// regressors, which have one head). These are the restarts of the refinement
    /// beside the blended [`Regressor::predict`].
    pub fn ambiguous_experts(&self, x: &[f32], min_posterior: f64) -> Vec<(f64, Vec<f64>)> {
        let (row, u) = self.map.expand(x);
        let Some(posterior) = self.gate.as_ref().map(|g| g.posterior(&u[..g.dims])) else { return Vec::new() };
        let mut likely: Vec<(usize, f64)> =
            posterior.iter().copied().enumerate().filter(|&(_, p)| p >= min_posterior).collect();
        if likely.len() < 2 {
            return Vec::new();
        }
        likely.sort_by(|a, b| b.1.total_cmp(&a.1));
        likely
            .into_iter()
            .map(|(h, p)| {
                let v = linear::apply(&self.heads[h], self.outputs, &row);
                let t = v.iter().enumerate().map(|(c, v)| self.target_mean[c] + self.target_scale[c] * v).collect();
                (p, t)
            })
            .collect()
    }

    /// Serialises (gzip; heads and the feature map as f32, the rest as f64).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new(MAGIC, VERSION);
        w.str(self.method.name());
        w.str(&self.info);
        w.u32(self.outputs as u32);
        w.f64(self.lambda_linear);
        w.f64(self.lambda_kernel);
        w.u32(self.map.principal as u32);
        w.f64(self.map.sigma);
        for v in [&self.map.mean, &self.map.scale, &self.map.projection, &self.map.omega, &self.map.phase] {
            w.f32s(&v.iter().map(|&x| x as f32).collect::<Vec<f32>>());
        }
        write_f64s(&mut w, &self.target_mean);
        write_f64s(&mut w, &self.target_scale);
        match &self.gate {
            None => w.u32(0),
            Some(g) => {
                w.u32(1);
                w.u32(g.dims as u32);
                for v in [&g.log_weight, &g.mean, &g.variance] {
                    write_f64s(&mut w, v);
                }
            }
        }
        w.u32(self.heads.len() as u32);
        for h in &self.heads {
            w.f32s(h);
        }
        gzip(&w.bytes)
    }

    /// Reads [`Regressor::to_bytes`], checking every size against the others.
    pub fn from_bytes(compressed: &[u8]) -> Result<Self, LearnError> {
        let bytes = gunzip(compressed).map_err(LearnError::Decompress)?;
        let mut r = Reader::new(&bytes, MAGIC, VERSION)?;
        let invalid =
            |problem: &str| LearnError::Bin(BinError::Invalid { what: "regressor".into(), problem: problem.into() });
        let name = r.str("method")?;
        let method = Method::parse(&name).ok_or_else(|| invalid(&format!("unknown method {name:?}")))?;
        let info = r.str("info")?;
        let outputs = r.u32("outputs")? as usize;
        let lambda_linear = r.f64("lambda_linear")?;
        let lambda_kernel = r.f64("lambda_kernel")?;
        let principal = r.u32("principal")? as usize;
        let sigma = r.f64("sigma")?;
        let limit = bytes.len() / 8;
        let mut vectors = Vec::new();
        for what in ["mean", "scale", "projection", "omega", "phase"] {
            vectors.push(r.f32s(what)?.into_iter().map(f64::from).collect::<Vec<f64>>());
        }
        let [mean, scale, projection, omega, phase]: [Vec<f64>; 5] =
            vectors.try_into().map_err(|_| invalid("vectors"))?;
        let (target_mean, target_scale) =
            (read_f64s(&mut r, "target mean", limit)?, read_f64s(&mut r, "target scale", limit)?);
        let gate = match r.u32("gate flag")? {
            0 => None,
            1 => {
                let dims = r.u32("gate dims")? as usize;
                let (log_weight, gm, variance) = (
                    read_f64s(&mut r, "gate weights", limit)?,
                    read_f64s(&mut r, "gate means", limit)?,
                    read_f64s(&mut r, "gate variances", limit)?,
                );
                if gm.len() != log_weight.len() * dims || variance.len() != gm.len() || dims > principal {
                    return Err(invalid("gate sizes"));
                }
                if variance.iter().any(|v| v.is_nan() || *v <= 0.0) {
                    return Err(invalid("gate variances must be positive"));
                }
                Some(Gate { dims, log_weight, mean: gm, variance })
            }
            _ => return Err(invalid("gate flag")),
        };
        let head_count = r.u32("head count")? as usize;
        let map = FeatureMap { mean, scale, projection, principal, omega, phase, sigma };
        let f = map.expanded_len();
        if head_count == 0 || head_count > 64 || gate.as_ref().is_some_and(|g| g.components() != head_count) {
            return Err(invalid("head count"));
        }
        let heads: Vec<Vec<f32>> = (0..head_count).map(|_| r.f32s("head")).collect::<Result<_, _>>()?;
        r.finish()?;
        let d = map.mean.len();
        let m = map.phase.len();
        if map.scale.len() != d
            || map.projection.len() != principal * d
            || map.omega.len() != m * principal
            || target_mean.len() != outputs
            || target_scale.len() != outputs
            || heads.iter().any(|h| h.len() != f * outputs)
        {
            return Err(invalid("inconsistent sizes"));
        }
        Ok(Self { method, map, gate, heads, outputs, target_mean, target_scale, lambda_linear, lambda_kernel, info })
    }
}

fn write_f64s(w: &mut Writer, v: &[f64]) {
    w.u32(v.len() as u32);
    for &x in v {
        w.f64(x);
    }
}

fn read_f64s(r: &mut Reader<'_>, what: &str, limit: usize) -> Result<Vec<f64>, BinError> {
    let n = r.u32(what)? as usize;
    if n > limit {
        return Err(BinError::Truncated { what: what.into(), needed: n * 8 });
    }
    (0..n).map(|_| r.f64(what)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> FitOptions {
        FitOptions {
            principal: 4,
            fourier: 300,
            components: 2,
            gate_dims: 2,
            sigma_factors: vec![0.5, 1.0, 2.0],
            lambdas_kernel: vec![1e-3, 1e-2, 0.1, 1.0],
            ..FitOptions::default()
        }
    }

    fn rms(m: &Regressor, x: &[Vec<f32>], y: &[Vec<f64>]) -> f64 {
        let s: f64 =
            x.iter().zip(y).map(|(a, b)| m.predict(a).iter().zip(b).map(|(p, t)| (p - t).powi(2)).sum::<f64>()).sum();
        (s / (x.len() * y[0].len()) as f64).sqrt()
    }

    /// Inputs on very different scales; a held-out set of the same law.
    fn inputs(n: usize, offset: usize) -> Vec<Vec<f32>> {
        (offset..offset + n)
            .map(|i| {
                let t = i as f32;
                vec![(t * 0.37).sin() * 100.0, (t * 0.113).cos() * 0.01, (t * 0.071).sin() * 2.0, (t * 0.029).cos()]
            })
            .collect()
    }

    #[test]
    fn ridge_recovers_a_linear_map_and_round_trips() {
        let x = inputs(300, 0);
        let y: Vec<Vec<f64>> =
            x.iter().map(|r| vec![0.02 * r[0] as f64 - 300.0 * r[1] as f64 + 1.5, 0.5 * r[2] as f64 - 2.0]).collect();
        let mut m =
            Regressor::fit(Method::Ridge, &x, &y, &FitOptions { lambdas_linear: vec![1e-8, 1e-4, 1.0], ..small() })
                .expect("fits");
        assert!(rms(&m, &x, &y) < 1e-4, "{}", rms(&m, &x, &y));
        m.info = "{\"views\": [\"front\"]}".into();
        assert_eq!(Regressor::from_bytes(&m.to_bytes()).expect("round trip"), m);
        assert!(Regressor::from_bytes(b"junk").is_err());
        assert!(matches!(Regressor::fit(Method::Ridge, &x[..3], &y[..3], &small()), Err(LearnError::Shape)));
        let mut bad = x.clone();
        bad[7][1] = f32::NAN;
        assert!(matches!(Regressor::fit(Method::Ridge, &bad, &y, &small()), Err(LearnError::NonFinite(7))));
    }

    #[test]
    fn kernel_recovers_a_nonlinear_function_ridge_cannot() {
        let law = |r: &[f32]| vec![((r[2] as f64) * 1.5).sin() * (r[3] as f64) + 0.3 * (r[0] as f64 / 100.0).powi(2)];
        let (x, xt) = (inputs(1500, 0), inputs(300, 5000));
        let (y, yt): (Vec<Vec<f64>>, Vec<Vec<f64>>) =
            (x.iter().map(|r| law(r)).collect(), xt.iter().map(|r| law(r)).collect());
        let ridge = Regressor::fit(Method::Ridge, &x, &y, &small()).expect("ridge");
        let kernel = Regressor::fit(Method::Kernel, &x, &y, &small()).expect("kernel");
        let (er, ek) = (rms(&ridge, &xt, &yt), rms(&kernel, &xt, &yt));
        assert!(ek < 0.05 && ek < 0.2 * er, "kernel {ek} vs ridge {er}");
        assert_eq!(Regressor::from_bytes(&kernel.to_bytes()).expect("round trip"), kernel);
    }

    #[test]
    fn mixture_fits_two_regimes_and_round_trips() {
        // Two clusters of inputs with opposite linear laws: one line cannot fit both.
        // Two features carry the cluster, so it is the leading principal direction.
        let make = |n: usize, offset: usize| -> (Vec<Vec<f32>>, Vec<Vec<f64>>) {
            (offset..offset + n)
                .map(|i| {
                    let t = ((i as f64) * 0.618).fract() * 2.0 - 1.0;
                    let side = if i % 2 == 0 { 1.0 } else { -1.0 };
                    let x = vec![
                        (side * 4.0 + 0.3 * t) as f32,
                        (side * 4.0 - 0.2 * t) as f32,
                        t as f32,
                        ((i as f64) * 0.3).sin() as f32 * 0.1,
                    ];
                    (x, vec![side * 2.0 * t])
                })
                .unzip()
        };
        let ((x, y), (xt, yt)) = (make(800, 0), make(200, 9000));
        let opts = FitOptions { principal: 4, fourier: 50, gate_dims: 1, lambdas_kernel: vec![1.0, 10.0], ..small() };
        let ridge = Regressor::fit(Method::Ridge, &x, &y, &opts).expect("ridge");
        let moe = Regressor::fit(Method::Mixture, &x, &y, &opts).expect("moe");
        let (er, em) = (rms(&ridge, &xt, &yt), rms(&moe, &xt, &yt));
        assert!(em < 0.05 && em < 0.1 * er, "moe {em} vs ridge {er}");
        assert_eq!(Regressor::from_bytes(&moe.to_bytes()).expect("round trip"), moe);
        // Inside a cluster one expert owns the answer: no restarts.
        assert!(moe.ambiguous_experts(&x[0], 0.2).is_empty());
        assert!(ridge.ambiguous_experts(&x[0], 0.0).is_empty());
        // Between the clusters both are likely: each expert's own answer, most probable
        // first, which the blend weighs by the posterior (two components: exactly).
        // Bisect the line between the clusters for the gate's even split.
        let at = |c: f32| vec![c, c, 0.5, 0.0];
        let first = |c: f32| {
            let (_, u) = moe.map.expand(&at(c));
            moe.gate.as_ref().map_or(0.0, |g| g.posterior(&u[..g.dims])[0])
        };
        let (mut lo, mut hi) = (-4.0f32, 4.0f32);
        assert!((first(lo) - 0.5) * (first(hi) - 0.5) < 0.0, "the gate does not split the clusters");
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if (first(mid) - 0.5) * (first(lo) - 0.5) > 0.0 { lo = mid } else { hi = mid }
        }
        let between = at(0.5 * (lo + hi));
        let experts = moe.ambiguous_experts(&between, 0.2);
        assert!(experts[0].0 >= experts[1].0 && experts[1].0 >= 0.2, "{experts:?}");
        assert!((experts[0].0 + experts[1].0 - 1.0).abs() < 1e-9);
        let blended: f64 = experts.iter().map(|(p, t)| p * t[0]).sum();
        assert!((blended - moe.predict(&between)[0]).abs() < 1e-9, "{blended} vs {:?}", moe.predict(&between));
        assert!((experts[0].1[0] - experts[1].1[0]).abs() > 1e-3, "the experts agree: {experts:?}");
    }
}
