//! The world model ω (SPEC §3): the ID model (encoder + inverse-dynamics MLP), and for LF-SP the
//! latent-future MLP on the ID encoder's top conv layer.

use tch::nn::{self, Module};
use tch::Tensor;

use super::encoder::{linear, Encoder};
use super::targets::{mean_cross_entropy, mean_squared_error, thresh_action};

/// Classes per action dimension: below −0.1, in between, above 0.1.
pub const ACTION_CLASSES: i64 = 3;

/// ω_ID's head: the latents of o_{t−1}, o_t, o_{t+1} and the other action of the window (masked
/// a_{t−1}) → a two-layer fully connected network → a softmax classifier per dimension of a_t
/// (paper: "fed into a two-layer fully-connected network, on top of which a softmax classifier").
#[derive(Debug)]
pub struct InverseDynamics {
    fc0: nn::Linear,
    fc1: nn::Linear,
    out: nn::Linear,
    action_dim: i64,
}

impl InverseDynamics {
    pub fn new(p: nn::Path, latent_dim: i64, action_dim: i64, hidden: i64) -> InverseDynamics {
        InverseDynamics {
            fc0: linear(&p / "fc0", 3 * latent_dim + action_dim, hidden),
            fc1: linear(&p / "fc1", hidden, hidden),
            out: linear(&p / "out", hidden, ACTION_CLASSES * action_dim),
            action_dim,
        }
    }

    /// Latents [B,L] ×3 and masked a_{t−1} [B,A] → logits [B,A,3] for masked a_t.
    pub fn forward(&self, z_prev: &Tensor, z_cur: &Tensor, z_next: &Tensor, a_prev: &Tensor) -> Tensor {
        let x = Tensor::cat(&[z_prev, z_cur, z_next, a_prev], 1); // [B,3L+A]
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
