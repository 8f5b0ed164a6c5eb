//! The self-model Λ_ψ: its own encoder on o_{t−1}, o_t → a shared (action-free) MLP →
//! concatenated with a proposed action → an MLP → T linear heads of |C|+1 logits over loss bins.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use super::encoder::{Encoder, linear};
use super::targets::{mean_cross_entropy, thresh_loss};

#[derive(Debug)]
pub struct SelfModel {
    pub encoder: Encoder,
    shared: nn::Linear,
    /// First action layer over [shared features, action]; the policy splits its weight in two.
    act0: nn::Linear,
    act1: nn::Linear,
    /// The T heads as one layer: rows i·(|C|+1) .. (i+1)·(|C|+1) are head i.
    heads: nn::Linear,
    hidden: i64,
    horizon: i64,
    bins: i64,
}

impl SelfModel {
    /// `bins` is |C|+1, the classes per head.
    pub fn new(p: nn::Path, encoder: Encoder, latent_dim: i64, action_dim: i64, hidden: i64, horizon: i64, bins: i64) -> SelfModel {
        SelfModel {
            encoder,
            shared: linear(&p / "shared", 2 * latent_dim, hidden),
            act0: linear(&p / "act0", hidden + action_dim, hidden),
            act1: linear(&p / "act1", hidden, hidden),
            heads: linear(&p / "heads", hidden, horizon * bins),
            hidden,
            horizon,
            bins,
        }
    }

    /// The action-free part: latents of o_{t−1}, o_t [B,L] ×2 → shared features [B,H].
    pub fn features(&self, z_prev: &Tensor, z_cur: &Tensor) -> Tensor {
        self.shared.forward(&Tensor::cat(&[z_prev, z_cur], 1)).relu() // [B,H]
    }

    /// Logits for proposed actions: features [B,H], actions [B,A] → [B,T,|C|+1]. The plain form,
    /// used in training.
    pub fn forward(&self, features: &Tensor, actions: &Tensor) -> Tensor {
        let h = self.act0.forward(&Tensor::cat(&[features, actions], 1)).relu(); // [B,H]
        self.tail(&h)
    }

    /// The part of the first action layer that sees only the features, computed once per decision:
    /// features [1,H] → W_f·f + b [1,H].
    pub fn feature_part(&self, features: &Tensor) -> Tensor {
        let w_f = self.act0.ws.narrow(1, 0, self.hidden); // [H,H]
        features.matmul(&w_f.tr()) + self.act0.bs.as_ref().expect("act0 has a bias") // [1,H]
    }

    /// Logits of K candidates sharing one state, as one batched product: the feature part [1,H]
    /// broadcast-added to candidates·W_aᵀ [K,H], then the rest of the MLP on [K,H] → [K,T,|C|+1].
    pub fn forward_candidates(&self, feature_part: &Tensor, candidates: &Tensor) -> Tensor {
        let action_dim = self.act0.ws.size()[1] - self.hidden;
        let w_a = self.act0.ws.narrow(1, self.hidden, action_dim); // [H,A]
        let h = (candidates.matmul(&w_a.tr()) + feature_part).relu(); // [K,H]
        self.tail(&h)
    }

    /// σ of K candidates sharing one state (the policy's decision): feature part [1,H], candidates
    /// [K,A] → [K]. Equal to `score(forward_candidates(..))`; with two bins (one threshold C, every
    /// profile) σ = Σ_i p_i(1) = Σ_i sigmoid(l_i1 − l_i0), so one difference row per head replaces
    /// the two-logit heads and the softmax over a [K,T,2] tensor, whose inner dimension of 2 made
    /// it the costliest part of a T = 40 decision.
    pub fn score_candidates(&self, feature_part: &Tensor, candidates: &Tensor) -> Tensor {
        if self.bins != 2 {
            return Self::score(&self.forward_candidates(feature_part, candidates));
        }
        let action_dim = self.act0.ws.size()[1] - self.hidden;
        let w_a = self.act0.ws.narrow(1, self.hidden, action_dim); // [H,A]
        // Bias folded into each product (addmm) and activations in place: the same values as the
        // plain ops, but each [K,H] layer is written once instead of three times. In the running
        // system 16 actors' working sets share one L3, so every buffer not written is a miss saved
        // (notes/performance.md).
        let mut h = feature_part.addmm(candidates, &w_a.tr()); // [K,H]
        let _ = h.relu_();
        let mut h = self.act1.bs.as_ref().expect("act1 has a bias").addmm(&h, &self.act1.ws.tr()); // [K,H]
        let _ = h.relu_();
        let w = self.heads.ws.view([self.horizon, 2, self.hidden]); // [T,2,H]
        let b = self.heads.bs.as_ref().expect("heads have a bias").view([self.horizon, 2]); // [T,2]
        let w_diff = w.select(1, 1) - w.select(1, 0); // [T,H]
        let b_diff = b.select(1, 1) - b.select(1, 0); // [T]
        let mut p = b_diff.addmm(&h, &w_diff.tr()); // [K,T]
        let _ = p.sigmoid_();
        p.sum_dim_intlist(&[1i64][..], false, Kind::Float) // [K]
    }

    fn tail(&self, h: &Tensor) -> Tensor {
        let h = self.act1.forward(h).relu(); // [B,H]
        self.heads.forward(&h).view([-1, self.horizon, self.bins]) // [B,T,|C|+1]
    }

    /// σ(a) = Σ_i Σ_c c·p_i(c), the expected bin index summed over the heads: logits [K,T,n] → [K].
    pub fn score(logits: &Tensor) -> Tensor {
        let n = logits.size()[2];
        let c = Tensor::arange(n, (Kind::Float, logits.device())); // [n]
        (logits.softmax(-1, Kind::Float) * c).sum_dim_intlist(&[1i64, 2][..], false, Kind::Float) // [K]
    }

    /// Per-example L_Λ: mean over heads of the cross-entropy against thresh_C of the recorded
    /// losses [B,T]. [B]
    pub fn loss(logits: &Tensor, losses: &Tensor, bins: &[f64]) -> Tensor {
        mean_cross_entropy(logits, &thresh_loss(losses, bins))
    }
}
