//! The body near a pose as a function of θ = [β (K), t (3), ψ, ω (3 per refined joint)].
//!
//! Shape is exact: SCAPE's gradients `A_t = R_p S_t(β) Q_t` are affine in β (Eq. 3.11
//! with `S_t = I + Σ_k β_k U_k,t`) and the rebuild (Eq. 3.10) is linear in A, so the
//! posed vertices are `P(β) = P_0 + Σ_k β_k D_k` — one rebuild per component.
//! Pose is linearised: a small rotation `ω_j` of joint j (in its own frame) turns the
//! vertices it drives (by dominant skinning joint) rigidly about the joint,
//! `P_i + Σ_j (W_j ω_j) × (P_i − J_j)` with `W_j` the joint's world rotation; the
//! refinement re-linearises (a true SCAPE rebuild) after each pose step.
//! The world body is `X = R_y(ψ) (P − c) + c + t`.

use crate::layout::Layout;
use bodyshape_body::Pose;
use bodyshape_scape::ScapeModel;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rayon::prelude::*;

/// Vertices per parallel task where every vertex is visited (posing, placing).
const VERTEX_BLOCK: usize = 2048;

/// The joints whose rotations refinement adjusts: the measurement pose's joints and
/// the pelvis, so a body that leans is not forced upright (the pelvis's turn about
/// the vertical overlaps the turn ψ; the joint prior holds it).
pub const REFINED_JOINTS: [&str; 15] = [
    "spine_lower",
    "spine_upper",
    "neck",
    "head",
    "shoulder_l",
    "shoulder_r",
    "elbow_l",
    "elbow_r",
    "hip_l",
    "hip_r",
    "knee_l",
    "knee_r",
    "wrist_l",
    "wrist_r",
    "pelvis",
];

/// θ's part of every vertex's Jacobian ([`LinearBody::vertex_jacobian_setup`]).
#[derive(Clone, Debug)]
pub struct JacobianSetup {
    /// `R_y(ψ)` and `dR_y/dψ`.
    turn: Matrix3<f64>,
    turn_derivative: Matrix3<f64>,
    /// World joint turns `W_j ω_j` (rad) `[J]`.
    joint_turns: Vec<Vector3<f64>>,
}

/// The linearisation of a SCAPE model at a pose.
#[derive(Clone, Debug)]
pub struct LinearBody {
    pub pose: Pose,
    pub base: Vec<Vector3<f64>>,
    /// `D_k` `[K][V]` (m per unit β_k).
    pub basis: Vec<Vec<Vector3<f64>>>,
    /// Pivot `c` of the turn: the centroid of `P_0` (m).
    pub pivot: Vector3<f64>,
    /// Offset from `P(β)` to where `ScapeModel::body` places the body (m), at the β
    /// of the linearisation.
    pub placement: Vector3<f64>,
    /// Refined joints: skeleton index, position `J_j` in the `P` frame (m) and world
    /// rotation `W_j`.
    pub joints: Vec<(usize, Vector3<f64>, Matrix3<f64>)>,
    /// The root joint (pelvis) in the `P` frame (m).
    pub root: Vector3<f64>,
    /// Per vertex, the refined joints (indices into `joints`) that drive it.
    pub drivers: Vec<Vec<u8>>,
    pub triangles: Vec<[u32; 3]>,
}

/// Rotation by ψ about the world's vertical (y) axis.
pub fn turn(psi: f64) -> Matrix3<f64> {
    let (s, c) = psi.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// `d turn(ψ) / dψ`.
pub fn turn_derivative(psi: f64) -> Matrix3<f64> {
    let (s, c) = psi.sin_cos();
    Matrix3::new(-s, 0.0, c, 0.0, 0.0, 0.0, -c, 0.0, -s)
}

impl LinearBody {
    /// The linearisation of `model` at `pose`, placed as `model.body(beta, pose)`:
    /// the pose's factors of Eq. 3.11 once, K + 1 gradient sets from them, rebuilt
    /// by multi-RHS solves (one batch per thread), and the placed body.
    pub fn new(model: &ScapeModel, beta: &[f64], pose: &Pose) -> Self {
        let k = model.components();
        let zero = vec![0.0; k];
        let factors = model.pose_factors(pose, true);
        // Gradients at β = 0 and at each unit β_k, rebuilt in one multi-RHS solve.
        let gradients: Vec<Vec<Matrix3<f64>>> = (0..=k)
            .into_par_iter()
            .map(|c| {
                let mut e = zero.clone();
                if c > 0 {
                    e[c - 1] = 1.0;
                }
                model.gradients_with(&e, &factors)
            })
            .collect();
        // The placed body (its own rebuild) alongside the basis's.
        let (rebuilt, placed) = rayon::join(|| model.rebuild_many(&gradients), || model.body(beta, pose));
        let mut rebuilt = rebuilt.into_iter();
        let base = rebuilt.next().unwrap_or_default();
        let basis: Vec<Vec<Vector3<f64>>> =
            rebuilt.map(|v| v.iter().zip(&base).map(|(a, b)| a - b).collect()).collect();
        let pivot = base.iter().sum::<Vector3<f64>>() / base.len().max(1) as f64;
        let mut body = Self {
            pose: pose.clone(),
            base,
            basis,
            pivot,
            placement: Vector3::zeros(),
            joints: Vec::new(),
            root: Vector3::zeros(),
            drivers: Vec::new(),
            triangles: model.body.template.triangles.clone(),
        };
        let posed = body.posed(beta);
        let world = placed.mesh.vertices_f64();
        body.placement = world.iter().zip(&posed).map(|(w, p)| w - p).sum::<Vector3<f64>>() / world.len().max(1) as f64;
        // World rotations W_j down the tree (parents come first).
        let sk = &model.body.skeleton;
        let local = pose.rotations();
        let mut world_rot: Vec<UnitQuaternion<f64>> = Vec::with_capacity(sk.len());
        for j in 0..sk.len() {
            let w = match sk.parents[j] {
                Some(p) => world_rot[p] * local[j],
                None => local[j],
            };
            world_rot.push(w);
        }
        body.root = placed.joints[0] - body.placement;
        body.joints = REFINED_JOINTS
            .iter()
            .filter_map(|name| sk.index(name))
            .map(|j| (j, placed.joints[j] - body.placement, world_rot[j].to_rotation_matrix().into_inner()))
            .collect();
        let descends = |mut d: usize, j: usize| loop {
            if d == j {
                break true;
            }
            match sk.parents[d] {
                Some(p) => d = p,
                None => break false,
            }
        };
        body.drivers = (0..body.base.len())
            .map(|i| {
                let d = model.body.skin.dominant(i);
                (0..body.joints.len()).filter(|&r| descends(d, body.joints[r].0)).map(|r| r as u8).collect()
            })
            .collect();
        body
    }

    /// Components K.
    pub fn components(&self) -> usize {
        self.basis.len()
    }

    /// Where each parameter sits in θ.
    pub fn layout(&self) -> Layout {
        Layout { components: self.components(), joints: self.joints.len() }
    }

    /// Length of θ: K + 4 + 3 × refined joints.
    pub fn parameters(&self) -> usize {
        self.layout().body()
    }

    /// θ at the linearisation for shape β: placed as the model places it, no turn,
    /// no joint change.
    pub fn initial_theta(&self, beta: &[f64]) -> Vec<f64> {
        let mut t = beta.to_vec();
        t.extend([self.placement.x, self.placement.y, self.placement.z, 0.0]);
        t.extend(std::iter::repeat_n(0.0, 3 * self.joints.len()));
        t
    }

    /// `P(β)` `[V]` at the linearisation's pose.
    pub fn posed(&self, beta: &[f64]) -> Vec<Vector3<f64>> {
        let mut p = self.base.clone();
        // In blocks of vertices, in parallel; each vertex sums its components in order.
        p.par_chunks_mut(VERTEX_BLOCK).enumerate().for_each(|(block, p)| {
            let from = block * VERTEX_BLOCK;
            for (d, &b) in self.basis.iter().zip(beta) {
                if b != 0.0 {
                    for (x, dx) in p.iter_mut().zip(&d[from..]) {
                        *x += dx * b;
                    }
                }
            }
        });
        p
    }

    /// World-frame joint rotation vectors `W_j ω_j` of θ.
    fn joint_turns(&self, theta: &[f64]) -> Vec<Vector3<f64>> {
        let layout = self.layout();
        self.joints
            .iter()
            .enumerate()
            .map(|(r, (_, _, w))| w * Vector3::from_column_slice(&theta[layout.joint(r)]))
            .collect()
    }

    /// `P_i` with the first-order joint turns of θ applied `[V]`.
    pub fn articulated(&self, theta: &[f64]) -> Vec<Vector3<f64>> {
        self.articulated_from(self.posed(&theta[..self.components()]), theta)
    }

    /// [`Self::articulated`] from `P(β)` `[V]` already computed by [`Self::posed`].
    pub fn articulated_from(&self, posed: Vec<Vector3<f64>>, theta: &[f64]) -> Vec<Vector3<f64>> {
        let turns = self.joint_turns(theta);
        let mut p = posed;
        if turns.iter().any(|w| w.norm() > 0.0) {
            p.par_iter_mut().with_min_len(VERTEX_BLOCK).zip(&self.drivers).for_each(|(x, drivers)| {
                let base = *x;
                for &r in drivers {
                    *x += turns[r as usize].cross(&(base - self.joints[r as usize].1));
                }
            });
        }
        p
    }

    /// World vertices `X(θ)` `[V]`.
    pub fn world(&self, theta: &[f64]) -> Vec<Vector3<f64>> {
        self.world_from(&self.articulated(theta), theta)
    }

    /// [`Self::world`] from the articulated `P_i` `[V]` of [`Self::articulated`].
    pub fn world_from(&self, articulated: &[Vector3<f64>], theta: &[f64]) -> Vec<Vector3<f64>> {
        let layout = self.layout();
        let t = Vector3::from_column_slice(&theta[layout.translation()]);
        let r = turn(theta[layout.turn()]);
        articulated.par_iter().with_min_len(VERTEX_BLOCK).map(|p| r * (p - self.pivot) + self.pivot + t).collect()
    }

    /// The root joint in the world at θ, and its Jacobian columns `[K + 4 + 3J]`
    /// (it moves with the placement only).
    pub fn root_world(&self, theta: &[f64]) -> (Vector3<f64>, Vec<Vector3<f64>>) {
        let layout = self.layout();
        let psi = theta[layout.turn()];
        let t = Vector3::from_column_slice(&theta[layout.translation()]);
        let at = turn(psi) * (self.root - self.pivot) + self.pivot + t;
        let mut cols = vec![Vector3::zeros(); self.parameters()];
        for (a, c) in layout.translation().enumerate() {
            cols[c] = Vector3::ith(a, 1.0);
        }
        cols[layout.turn()] = turn_derivative(psi) * (self.root - self.pivot);
        (at, cols)
    }

    /// `∂X_i/∂θ` as `[K + 4 + 3J]` columns, given `P_i(β)` (before joint turns) and
    /// the articulated `P_i` of θ.
    pub fn vertex_jacobian(
        &self,
        theta: &[f64],
        i: usize,
        posed_i: &Vector3<f64>,
        articulated_i: &Vector3<f64>,
    ) -> Vec<Vector3<f64>> {
        self.vertex_jacobian_with(&self.vertex_jacobian_setup(theta), i, posed_i, articulated_i)
    }

    /// What [`Self::vertex_jacobian`] needs of θ for every vertex: `R_y(ψ)`, its
    /// derivative and the world joint turns `W_j ω_j` `[J]`, computed once for many
    /// vertices.
    pub fn vertex_jacobian_setup(&self, theta: &[f64]) -> JacobianSetup {
        let psi = theta[self.layout().turn()];
        JacobianSetup { turn: turn(psi), turn_derivative: turn_derivative(psi), joint_turns: self.joint_turns(theta) }
    }

    /// [`Self::vertex_jacobian`] with θ's [`JacobianSetup`].
    pub fn vertex_jacobian_with(
        &self,
        setup: &JacobianSetup,
        i: usize,
        posed_i: &Vector3<f64>,
        articulated_i: &Vector3<f64>,
    ) -> Vec<Vector3<f64>> {
        let r = setup.turn;
        // The joint turns act on P_i(β) too: d/dβ of Σ_j ω_j × (P − J_j) is
        // (Σ_j ω_j) × D, the turns of the joints driving the vertex summed.
        let spin: Vector3<f64> = self.drivers[i].iter().map(|&j| setup.joint_turns[j as usize]).sum();
        let mut cols: Vec<Vector3<f64>> = Vec::with_capacity(self.parameters());
        cols.extend(self.basis.iter().map(|d| r * (d[i] + spin.cross(&d[i]))));
        cols.extend([Vector3::x(), Vector3::y(), Vector3::z()]);
        cols.push(setup.turn_derivative * (articulated_i - self.pivot));
        let start = cols.len();
        cols.resize(start + 3 * self.joints.len(), Vector3::zeros());
        for &j in &self.drivers[i] {
            let (_, at, w) = &self.joints[j as usize];
            let arm = posed_i - at;
            for a in 0..3 {
                cols[start + 3 * j as usize + a] = r * w.column(a).cross(&arm);
            }
        }
        cols
    }

    /// The pose with θ's joint turns applied (exactly, as rotations).
    pub fn pose_after(&self, theta: &[f64]) -> Pose {
        let layout = self.layout();
        let mut pose = self.pose.clone();
        for (r, (j, _, _)) in self.joints.iter().enumerate() {
            let w = Vector3::from_column_slice(&theta[layout.joint(r)]);
            if w.norm() > 0.0 {
                pose.rotate(*j, UnitQuaternion::from_scaled_axis(w));
            }
        }
        pose
    }
}
