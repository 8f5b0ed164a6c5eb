//! Discretised targets and the per-example losses built on them (supplement, "Model architectures
//! and losses").

use tch::{Kind, Tensor};

/// The ID world model's 3-class target per action dimension: thresh(a)_i = 1[a_i > −0.1] + 1[a_i > 0.1].
/// `a` is f32 [..., A]; the result is i64 of the same shape. The comparison runs in f32, so an action
/// stored as exactly −0.1 or 0.1 is not above its own threshold.
pub fn thresh_action(a: &Tensor) -> Tensor {
    a.gt(-0.1).to_kind(Kind::Int64) + a.gt(0.1).to_kind(Kind::Int64)
}

/// The self-model's target bin: thresh_C(l) = Σ_{c∈C} 1[l > c] (so l == c is not above c).
/// `l` is f32 of any shape; the result is i64 of that shape, in 0..=|C|.
pub fn thresh_loss(l: &Tensor, bins: &[f64]) -> Tensor {
    let mut bin = l.zeros_like().to_kind(Kind::Int64);
    for &c in bins {
        bin += l.gt(c).to_kind(Kind::Int64);
    }
    bin
}

/// Softmax cross-entropy averaged over the middle axis: logits [B,D,n], classes [B,D] → [B].
/// This is L_ID (D action dimensions, 3 classes) and L_Λ (D = T heads, |C|+1 bins) per example.
pub(crate) fn mean_cross_entropy(logits: &Tensor, classes: &Tensor) -> Tensor {
    let log_p = logits.log_softmax(-1, Kind::Float); // [B,D,n]
    let picked = log_p.gather(2, &classes.unsqueeze(-1), false).squeeze_dim(-1); // [B,D]
    -picked.mean_dim(1, false, Kind::Float) // [B]
}

/// ℓ2 loss per example: mean squared error over the latent, [B,D] × [B,D] → [B].
pub(crate) fn mean_squared_error(prediction: &Tensor, target: &Tensor) -> Tensor {
    (prediction - target).square().mean_dim(1, false, Kind::Float)
}
