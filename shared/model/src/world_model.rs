//! The world model ω: the ID model (encoder + inverse-dynamics MLP), and for LF-SP the
//! latent-future MLP on the ID encoder's top conv layer.

use tch::Tensor;
use tch::nn::{self, Module};

use super::encoder::{Encoder, linear};
use super::targets::{mean_cross_entropy, mean_squared_error, thresh_action};

/// Classes per action dimension: below −0.1, in between, above 0.1.
pub const ACTION_CLASSES: i64 = 3;

/// ω_ID's head: the latents of o_{t−1}, o_t, o_{t+1} (late fusion: one per frame; early fusion:
/// one of the stacked window) and the other action of the window (masked a_{t−1}) → a two-layer
/// fully connected network → a softmax classifier per dimension of a_t (paper: "fed into a
/// two-layer fully-connected network, on top of which a softmax classifier").
#[derive(Debug)]
pub struct InverseDynamics {
    fc0: nn::Linear,
    fc1: nn::Linear,
    out: nn::Linear,
    action_dim: i64,
}

impl InverseDynamics {
    /// `latents` per example: 3 (late fusion) or 1 (early fusion).
    pub fn new(p: nn::Path, latents: i64, latent_dim: i64, action_dim: i64, hidden: i64) -> InverseDynamics {
        InverseDynamics {
            fc0: linear(&p / "fc0", latents * latent_dim + action_dim, hidden),
            fc1: linear(&p / "fc1", hidden, hidden),
            out: linear(&p / "out", hidden, ACTION_CLASSES * action_dim),
            action_dim,
        }
    }

    /// Latents [B,L] (×3 or ×1) and masked a_{t−1} [B,A] → logits [B,A,3] for masked a_t.
    pub fn forward(&self, latents: &[&Tensor], a_prev: &Tensor) -> Tensor {
        let x = Tensor::cat(&[latents, &[a_prev]].concat(), 1); // [B,nL+A]
        let h = self.fc0.forward(&x).relu(); // [B,H]
        let h = self.fc1.forward(&h).relu(); // [B,H]
        self.out.forward(&h).view([-1, self.action_dim, ACTION_CLASSES]) // [B,A,3]
    }

    /// Per-example L_ID: mean over dimensions of the cross-entropy against thresh(masked a_t). [B]
    pub fn loss(logits: &Tensor, masked_action: &Tensor) -> Tensor {
        mean_cross_entropy(logits, &thresh_action(masked_action))
    }
}

/// ω_LF: the top-conv latents of o_{t−1}, o_t and the actions a_{t−1}, a_t → an MLP → the top-conv
/// latent of o_{t+1}. It takes the masked actions, the ones that acted on the world (ours: the paper
/// says "past actions"; a force on an empty slot changes nothing, so the raw one only adds noise).
#[derive(Debug)]
pub struct LatentFuture {
    fc0: nn::Linear,
    fc1: nn::Linear,
    out: nn::Linear,
}

impl LatentFuture {
    pub fn new(p: nn::Path, top_dim: i64, action_dim: i64, hidden: i64) -> LatentFuture {
        LatentFuture {
            fc0: linear(&p / "fc0", 2 * top_dim + 2 * action_dim, hidden),
            fc1: linear(&p / "fc1", hidden, hidden),
            out: linear(&p / "out", hidden, top_dim),
        }
    }

    /// Top latents [B,D] ×2 and actions [B,A] ×2 → predicted top latent of o_{t+1} [B,D].
    pub fn forward(&self, top_prev: &Tensor, top_cur: &Tensor, a_prev: &Tensor, a_cur: &Tensor) -> Tensor {
        let x = Tensor::cat(&[top_prev, top_cur, a_prev, a_cur], 1); // [B,2D+2A]
        let h = self.fc0.forward(&x).relu(); // [B,H]
        let h = self.fc1.forward(&h).relu(); // [B,H]
        self.out.forward(&h) // [B,D]
    }

    /// Per-example L_LF (ℓ2, mean over the latent). The target is detached: L_LF trains θ_LF only. [B]
    pub fn loss(prediction: &Tensor, top_next: &Tensor) -> Tensor {
        mean_squared_error(prediction, &top_next.detach())
    }
}

/// The world model of one variant: the ID encoder and head, plus the LF head for LF-SP.
#[derive(Debug)]
pub struct WorldModel {
    pub encoder: Encoder,
    pub id: InverseDynamics,
    pub lf: Option<LatentFuture>,
}

impl WorldModel {
    /// Whether the encoder takes the stacked window (early fusion) rather than single frames.
    pub fn early_fusion(&self) -> bool {
        self.encoder.frames_in() > 1
    }

    /// ID logits [B,A,3] for windows of u8 frames [B,3,H,W,3] and masked a_{t−1} [B,A]; also the
    /// per-frame top conv latents [B,3,D] when `with_tops` (for LF, detached in early fusion, where
    /// they come from a second pass over still windows).
    pub fn id_forward(&self, frames: &Tensor, a_prev: &Tensor, with_tops: bool) -> (Tensor, Option<Tensor>) {
        let b = frames.size()[0];
        if self.early_fusion() {
            let (_, z) = self.encoder.forward(frames); // [B,L]
            let tops = with_tops.then(|| {
                tch::no_grad(|| self.encoder.forward(&frames.flatten(0, 1)).0).view([b, 3, -1]) // [B,3,D]
            });
            (self.id.forward(&[&z], a_prev), tops)
        } else {
            let (top, z) = self.encoder.forward(&frames.flatten(0, 1)); // [3B,D], [3B,L]
            let z = z.view([b, 3, -1]); // [B,3,L]
            let logits = self.id.forward(&[&z.select(1, 0), &z.select(1, 1), &z.select(1, 2)], a_prev);
            (logits, with_tops.then(|| top.view([b, 3, -1])))
        }
    }
}
