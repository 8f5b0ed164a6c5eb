//! The policy: K uniform candidates, scored by the self-model's expected loss bins,
//! one sampled from π ∝ exp(β σ). RP variants, and every variant until two frames exist, act
//! uniformly at random. All randomness comes from tch's RNG, which the caller seeds.

use tch::{Kind, Tensor};

use super::models::{Encoding, Models};
use protocol::config::Config;

#[derive(Debug, Clone)]
pub struct Policy {
    self_model: bool,
    candidates: i64,
    beta: f64,
    action_dim: i64,
}

impl Policy {
    pub fn new(config: &Config) -> Policy {
        Policy {
            self_model: config.model.variant.uses_self_model_policy(),
            candidates: config.policy.candidates as i64,
            beta: config.policy.beta,
            action_dim: config.action_dim() as i64,
        }
    }

    /// Choose a_t from the encodings of o_{t−1} (None until the history holds two frames) and o_t.
    pub fn act(&self, models: &Models, prev: Option<&Encoding>, cur: &Encoding) -> Vec<f32> {
        self.decide(models, prev, cur).0
    }

    /// `act`, and what the decision looked like when the self-model made it: None when the action
    /// was drawn without it (an RP variant, or before two frames of the scene). Non-finite scores
    /// still give a decision (acted on uniformly, every candidate in play), which tallies leave out.
    pub fn decide(&self, models: &Models, prev: Option<&Encoding>, cur: &Encoding) -> (Vec<f32>, Option<Decision>) {
        let (action, scored) = self.decide_scored(models, prev, cur);
        (action, scored.map(|s| s.decision))
    }

    /// `decide`, with every candidate and its σ (the actor's instruments read which actions the
    /// self-model rates high: pushes in play, moves towards an object in view).
    pub fn decide_scored(&self, models: &Models, prev: Option<&Encoding>, cur: &Encoding) -> (Vec<f32>, Option<Scored>) {
        tch::no_grad(|| {
            let (action, scored) = match prev {
                Some(prev) if self.self_model => {
                    let candidates = self.uniform(self.candidates, models); // [K,A]
                    let scores = score_candidates(models, prev, cur, &candidates); // [K]
                    let chosen = sample_boltzmann(&scores, self.beta);
                    let sigma = Vec::<f32>::try_from(scores.to_device(tch::Device::Cpu)).expect("f32 scores");
                    let decision = Decision::new(&sigma, self.beta, chosen as usize);
                    let all = Vec::<f32>::try_from(candidates.to_device(tch::Device::Cpu).flatten(0, 1)).expect("f32 candidates");
                    let scored = Scored { decision, candidates: all, sigma, action_dim: self.action_dim as usize };
                    (candidates.get(chosen), Some(scored))
                }
                _ => (self.uniform(1, models).get(0), None),
            }; // [A]
            (Vec::<f32>::try_from(action.to_device(tch::Device::Cpu)).expect("f32 action"), scored)
        })
    }

    /// Index of the candidate sampled from π ∝ exp(β σ) among `candidates` [K,A].
    pub fn choose(&self, models: &Models, prev: &Encoding, cur: &Encoding, candidates: &Tensor) -> i64 {
        let scores = score_candidates(models, prev, cur, candidates); // [K]
        sample_boltzmann(&scores, self.beta)
    }

    fn uniform(&self, k: i64, models: &Models) -> Tensor {
        Tensor::rand([k, self.action_dim], (Kind::Float, models.device())) * 2.0 - 1.0 // [K,A] in [−1,1)
    }
}

/// A decision with what it chose among: the K candidates (row-major [K,A]) and their σ.
#[derive(Debug, Clone, PartialEq)]
pub struct Scored {
    pub decision: Decision,
    pub candidates: Vec<f32>,
    pub sigma: Vec<f32>,
    pub action_dim: usize,
}

impl Scored {
    /// Candidate `k`'s action.
    pub fn candidate(&self, k: usize) -> &[f32] {
        &self.candidates[k * self.action_dim..(k + 1) * self.action_dim]
    }
}

/// One decision of the curious policy: σ of the chosen candidate and of all K, and how many
/// candidates π ∝ exp(β σ) effectively chose among — exp of its entropy, K when σ is flat and 1
/// when one candidate takes all. What drives behaviour is σ's spread over the candidates times β,
/// not its level: a self-model that rates every action alike acts at random, however high it rates
/// them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    pub sigma_chosen: f64,
    pub sigma_mean: f64,
    /// max − min of σ over the candidates.
    pub sigma_spread: f64,
    pub effective_candidates: f64,
}

impl Decision {
    /// From the K candidates' σ, β, and the index sampled.
    pub fn new(sigma: &[f32], beta: f64, chosen: usize) -> Decision {
        let (lo, hi) = sigma.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &s| (lo.min(f64::from(s)), hi.max(f64::from(s))));
        let mean = sigma.iter().map(|&s| f64::from(s)).sum::<f64>() / sigma.len() as f64;
        // H(π) = log Z − E_π[βσ − m] with the logits shifted by their max m, so exp never overflows.
        let shifted: Vec<f64> = sigma.iter().map(|&s| beta * (f64::from(s) - hi)).collect();
        let z: f64 = shifted.iter().map(|x| x.exp()).sum();
        let mean_logit = shifted.iter().map(|x| x.exp() * x).sum::<f64>() / z;
        let entropy = z.ln() - mean_logit;
        Decision {
            sigma_chosen: f64::from(sigma[chosen]),
            sigma_mean: mean,
            sigma_spread: hi - lo,
            effective_candidates: if entropy.is_finite() { entropy.exp() } else { sigma.len() as f64 },
        }
    }
}

/// σ for each of K candidate actions [K,A] in the state (o_{t−1}, o_t): the encodings and the
/// action-free part of the self-model run once, the action-dependent part as one batched product.
pub fn score_candidates(models: &Models, prev: &Encoding, cur: &Encoding, candidates: &Tensor) -> Tensor {
    tch::no_grad(|| {
        let sm = &models.sm;
        let features = sm.features(&prev.sm, &cur.sm); // [1,H]
        let part = sm.feature_part(&features); // [1,H]
        sm.score_candidates(&part, &candidates.to_device(models.device())) // [K]
    })
}

/// Sample an index from π ∝ exp(β·scores) (β = 0: uniform) with tch's RNG.
///
/// Scores that are not all finite (a self-model gone NaN or infinite) give a uniform choice
/// instead: softmax turns one NaN into all-NaN probabilities, on which `multinomial` panics and
/// takes the actor down, and there is no meaningful ranking left to follow anyway. Acting
/// uniformly — the RP policy — keeps the actor gathering data until good weights arrive.
pub fn sample_boltzmann(scores: &Tensor, beta: f64) -> i64 {
    let scaled = scores.to_kind(Kind::Double) * beta; // [K]
    let k = scaled.size1().expect("scores are one-dimensional");
    if !bool::try_from(scaled.isfinite().all()).unwrap_or(false) {
        return Tensor::randint(k, [1], (Kind::Int64, scores.device())).int64_value(&[0]);
    }
    scaled.softmax(0, Kind::Double).multinomial(1, true).int64_value(&[0])
}
