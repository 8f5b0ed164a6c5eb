//! Self-prediction maps (the paper's Figure 5): the self-model's σ(a) — its expected loss bins
//! summed over the horizon — for a grid of actions in one state, with the current weights. Two
//! grids: ego-motion (forward speed down the rows, from +1 at the top, yaw rate across from −1) and
//! a push on the object in slot 0 (force z down the rows, force x across); every other entry is 0.
//! `actor selfpred` draws them for a rollout, the live page for the state an actor is in.

use protocol::wire::ActionLayout;
use serde::Serialize;
use tch::{Kind, Tensor};

use super::{Encoding, Models, score_candidates};

/// Entries of the action vector the maps' axes move (`protocol::wire::ActionLayout`).
pub const FORWARD: usize = ActionLayout::FORWARD;
pub const YAW: usize = ActionLayout::YAW;
pub const SLOT0_FORCE_X: usize = ActionLayout::force(0, 0);
pub const SLOT0_FORCE_Z: usize = ActionLayout::force(0, 2);

/// A map's axis values: cell i of g runs from −1 to +1 (rows from +1 at the top to −1).
pub fn axis_value(i: usize, g: usize) -> f32 {
    if g <= 1 { 0.0 } else { -1.0 + 2.0 * i as f32 / (g - 1) as f32 }
}

/// The cell (row, column) of a g×g map whose action is nearest to (row value, column value).
pub fn cell_of(row_value: f32, col_value: f32, g: usize) -> (usize, usize) {
    let index = |v: f32| (((v.clamp(-1.0, 1.0) + 1.0) / 2.0 * (g - 1) as f32).round() as usize).min(g - 1);
    (g - 1 - index(row_value), index(col_value))
}

/// Candidates [g²,A] over a g×g grid placed at action entries `row_entry` and `col_entry`.
pub fn grid_candidates(g: usize, action_dim: usize, row_entry: usize, col_entry: usize) -> Tensor {
    let mut rows = vec![0f32; g * g * action_dim];
    for r in 0..g {
        for c in 0..g {
            let a = &mut rows[(r * g + c) * action_dim..][..action_dim];
            a[row_entry] = -axis_value(r, g);
            a[col_entry] = axis_value(c, g);
        }
    }
    Tensor::from_slice(&rows).view([(g * g) as i64, action_dim as i64])
}

/// σ over both grids in one state, row-major [g·g] each.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SelfPredMaps {
    pub grid: usize,
    /// Rows: forward speed from +1 down to −1; columns: yaw rate from −1 to +1.
    pub ego: Vec<f32>,
    /// Rows: force z on slot 0 from +1 down to −1; columns: force x from −1 to +1.
    pub push: Vec<f32>,
}

impl SelfPredMaps {
    /// Score both g×g grids in the state (o_{t−1}, o_t).
    pub fn compute(models: &Models, prev: &Encoding, cur: &Encoding, g: usize) -> SelfPredMaps {
        let a = models.architecture.action_dim as usize;
        let scores = |grid: &Tensor| -> Vec<f32> {
            Vec::try_from(score_candidates(models, prev, cur, grid).to_kind(Kind::Float)).expect("f32 scores")
        };
        SelfPredMaps {
            grid: g,
            ego: scores(&grid_candidates(g, a, FORWARD, YAW)),
            push: scores(&grid_candidates(g, a, SLOT0_FORCE_Z, SLOT0_FORCE_X)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_span_the_action_square_with_forward_up_and_the_rest_zero() {
        let g = grid_candidates(3, 8, FORWARD, YAW);
        assert_eq!(g.size(), [9, 8]);
        let row = |i: i64| Vec::<f32>::try_from(g.get(i)).unwrap();
        assert_eq!(row(0)[..2], [1.0, -1.0]); // top left: full forward, full left turn
        assert_eq!(row(4)[..2], [0.0, 0.0]);
        assert_eq!(row(8)[..2], [-1.0, 1.0]);
        assert!((0..9).all(|i| row(i)[2..].iter().all(|&v| v == 0.0)));
        let push = grid_candidates(3, 8, SLOT0_FORCE_Z, SLOT0_FORCE_X);
        let r = Vec::<f32>::try_from(push.get(2)).unwrap();
        assert_eq!((r[0], r[1], r[2], r[4]), (0.0, 0.0, 1.0, 1.0));
    }

    #[test]
    fn an_action_is_marked_in_the_cell_that_holds_it() {
        let g = 5;
        for (r, c) in [(0, 0), (2, 3), (4, 4), (1, 0)] {
            // The action of cell (r, c), as grid_candidates places it.
            assert_eq!(cell_of(-axis_value(r, g), axis_value(c, g), g), (r, c));
        }
        assert_eq!(cell_of(7.0, -7.0, g), (0, 0), "out-of-range actions clamp to the edge");
    }
}
