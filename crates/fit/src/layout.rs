//! Where each parameter sits in the refinement's parameter vector
//! `θ = [β (K), t (3, m), ψ (rad), ω (3 per refined joint, rad), δ (px)]`.
//!
//! `β` are the shape space's PCA coefficients, `t` the world translation of `P(β)`,
//! `ψ` the body's turn about the vertical, `ω_j` each refined joint's small rotation
//! in its own frame ([`crate::linear_body::REFINED_JOINTS`] order) and `δ` the
//! outline offset, present only when it is fitted (a θ without it reads δ = 0).

use std::ops::Range;

/// The layout of θ for a body of `components` shape components and `joints` refined
/// joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    pub components: usize,
    pub joints: usize,
}

/// What one entry of θ is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Parameter {
    /// Shape coefficient `β_k`.
    Shape(usize),
    /// World translation along axis 0 (x), 1 (y, vertical) or 2 (z), m.
    Translation(usize),
    /// The turn ψ about the vertical, rad.
    Turn,
    /// Refined joint `joint`'s rotation about its own `axis`, rad.
    Joint { joint: usize, axis: usize },
    /// The outline offset δ, px.
    OutlineOffset,
}

impl Layout {
    /// Shape coefficients β `[K]`.
    pub fn shape(&self) -> Range<usize> {
        0..self.components
    }

    /// The placement: translation `t` (3) and turn ψ (1).
    pub fn placement(&self) -> Range<usize> {
        self.components..self.components + 4
    }

    /// Translation `t` (3, m).
    pub fn translation(&self) -> Range<usize> {
        self.components..self.components + 3
    }

    /// The vertical translation `t_y` (m).
    pub fn height(&self) -> usize {
        self.components + 1
    }

    /// The turn ψ (rad).
    pub fn turn(&self) -> usize {
        self.components + 3
    }

    /// All joint rotations `[3J]` (rad).
    pub fn joint_rotations(&self) -> Range<usize> {
        self.placement().end..self.body()
    }

    /// Refined joint `r`'s rotation `ω_r` (3, rad).
    pub fn joint(&self, r: usize) -> Range<usize> {
        let at = self.placement().end + 3 * r;
        at..at + 3
    }

    /// Length of the body's part of θ: K + 4 + 3J.
    pub fn body(&self) -> usize {
        self.placement().end + 3 * self.joints
    }

    /// The outline offset δ (px), after the body's parameters.
    pub fn outline_offset(&self) -> usize {
        self.body()
    }

    /// What entry `p` of θ is.
    pub fn parameter(&self, p: usize) -> Parameter {
        let k = self.components;
        if p < k {
            Parameter::Shape(p)
        } else if p < self.turn() {
            Parameter::Translation(p - k)
        } else if p == self.turn() {
            Parameter::Turn
        } else if p < self.body() {
            let r = p - self.placement().end;
            Parameter::Joint { joint: r / 3, axis: r % 3 }
        } else {
            Parameter::OutlineOffset
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_entry_has_one_meaning_and_the_ranges_tile_theta() {
        let layout = Layout { components: 5, joints: 2 };
        assert_eq!(layout.body(), 5 + 4 + 6);
        let kinds: Vec<Parameter> = (0..=layout.body()).map(|p| layout.parameter(p)).collect();
        assert_eq!(kinds[4], Parameter::Shape(4));
        assert_eq!(kinds[layout.height()], Parameter::Translation(1));
        assert_eq!(kinds[layout.turn()], Parameter::Turn);
        assert_eq!(kinds[layout.joint(1).start + 2], Parameter::Joint { joint: 1, axis: 2 });
        assert_eq!(kinds[layout.outline_offset()], Parameter::OutlineOffset);
        assert_eq!(layout.shape().end, layout.translation().start);
        assert_eq!(layout.placement().end, layout.joint_rotations().start);
        assert_eq!(layout.joint(0).start, layout.joint_rotations().start);
        assert_eq!(layout.joint(1).end, layout.joint_rotations().end);
    }
}
