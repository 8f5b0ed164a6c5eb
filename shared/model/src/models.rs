//! `Models`: the world model (+LF) and self-model of one variant on one device, with their stores.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor, nn};

use super::encoder::{Encoder, EncoderOptions};
use super::self_model::SelfModel;
use super::world_model::{InverseDynamics, LatentFuture, WorldModel};
use crate::weights::{self, WeightsError, WeightsFile};
use protocol::config::{Config, Fusion, LossScale, Variant};

/// Every number that fixes a tensor's shape; written into weight headers and compared on load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Architecture {
    pub encoder_channels: Vec<i64>,
    pub latent_dim: i64,
    pub id_hidden: i64,
    pub lf_hidden: i64,
    pub sm_hidden: i64,
    pub image_height: i64,
    pub image_width: i64,
    pub action_dim: i64,
    pub horizon: i64,
    /// |C|+1, the classes of each self-model head.
    pub loss_classes: i64,
    /// Cap on the encoder's max-pools (None, and absent in older files: the paper's every other layer).
    #[serde(default)]
    pub max_pools: Option<i64>,
    /// Where the ID world model fuses its frames (absent in older files: late, the paper's).
    #[serde(default)]
    pub id_fusion: Fusion,
}

impl Architecture {
    pub fn from_config(c: &Config) -> Architecture {
        let m = &c.model;
        Architecture {
            encoder_channels: m.encoder_channels.clone(),
            latent_dim: m.latent_dim,
            id_hidden: m.id_hidden,
            lf_hidden: m.lf_hidden,
            sm_hidden: m.sm_hidden,
            image_height: c.playroom.image_height.into(),
            image_width: c.playroom.image_width.into(),
            action_dim: c.action_dim() as i64,
            horizon: c.policy.horizon as i64,
            loss_classes: c.policy.loss_bins.len() as i64 + 1,
            max_pools: m.max_pools.map(|p| p as i64),
            id_fusion: m.id_fusion,
        }
    }

    /// "field: ours X, theirs Y" for every field that differs (empty when equal).
    pub fn differences(&self, theirs: &Architecture) -> Vec<String> {
        let (a, b) = (serde_json::to_value(self).unwrap(), serde_json::to_value(theirs).unwrap());
        let (a, b) = (a.as_object().unwrap(), b.as_object().unwrap());
        a.iter()
            .filter(|(k, v)| b.get(*k) != Some(v))
            .map(|(k, v)| format!("{k}: model {v}, file {}", b.get(k).map_or("missing".into(), |x| x.to_string())))
            .collect()
    }
}

/// The encodings of a batch of frames, computed once and shared by the WM loss and the policy.
#[derive(Debug)]
pub struct Encoding {
    /// The u8 frames themselves [B,H,W,3] on the models' device (early fusion encodes the window).
    pub frame: Tensor,
    /// WM encoder latent [B,L] (late fusion only: early fusion has no per-frame ID latent).
    pub wm: Option<Tensor>,
    /// WM encoder top conv layer, flattened [B,D]: the LF latent space (LF-SP only).
    pub wm_top: Option<Tensor>,
    /// SM encoder latent [B,Ls].
    pub sm: Tensor,
}

impl Encoding {
    /// Row `i` as an encoding of one frame (B = 1); shares storage.
    pub fn row(&self, i: i64) -> Encoding {
        Encoding {
            frame: self.frame.narrow(0, i, 1),
            wm: self.wm.as_ref().map(|t| t.narrow(0, i, 1)),
            wm_top: self.wm_top.as_ref().map(|t| t.narrow(0, i, 1)),
            sm: self.sm.narrow(0, i, 1),
        }
    }
}

/// The world model (ID, and LF for LF-SP) and the self-model of one variant. Each parameter group
/// (WM encoder, ID head, LF head, SM) has its own `VarStore`, so the groups stay separate for the
/// optimiser and the IDRW encoder can be frozen alone.
pub struct Models {
    pub variant: Variant,
    pub profile: String,
    pub architecture: Architecture,
    pub loss_bins: Vec<f64>,
    /// The unit of `loss_bins` (`policy.loss_scale`).
    pub loss_scale: LossScale,
    /// The largest |weight| a loaded blob may hold (`transport.max_weight`).
    pub max_weight: f32,
    pub wm: WorldModel,
    pub sm: SelfModel,
    device: Device,
    pub(crate) wm_encoder_vs: nn::VarStore,
    pub(crate) wm_id_vs: nn::VarStore,
    pub(crate) lf_vs: Option<nn::VarStore>,
    pub(crate) sm_vs: nn::VarStore,
}

impl std::fmt::Debug for Models {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Models").field("variant", &self.variant).field("architecture", &self.architecture).finish()
    }
}

impl Models {
    /// Build fresh models (conv init from `model.conv_init`, Xavier elsewhere) from tch's RNG
    /// (seed it with `tch::manual_seed`).
    pub fn new(config: &Config, device: Device) -> Models {
        let arch = Architecture::from_config(config);
        let variant = config.model.variant;
        let early = arch.id_fusion == Fusion::Early;
        let encoder = |p: nn::Path, frames_in: i64| {
            let options = EncoderOptions { max_pools: arch.max_pools, init: config.model.conv_init, frames_in };
            Encoder::new(p, &arch.encoder_channels, arch.latent_dim, arch.image_height, arch.image_width, options)
        };
        // Creation order fixes which random numbers each group draws; keep it.
        let mut wm_encoder_vs = nn::VarStore::new(device);
        let wm_encoder = encoder(wm_encoder_vs.root() / "wm" / "encoder", if early { 3 } else { 1 });
        let wm_id_vs = nn::VarStore::new(device);
        let latents = if early { 1 } else { 3 };
        let id = InverseDynamics::new(wm_id_vs.root() / "wm" / "id", latents, arch.latent_dim, arch.action_dim, arch.id_hidden);
        let (lf_vs, lf) = if variant.has_latent_future() {
            let vs = nn::VarStore::new(device);
            let lf = LatentFuture::new(vs.root() / "lf", wm_encoder.top_dim(), arch.action_dim, arch.lf_hidden);
            (Some(vs), Some(lf))
        } else {
            (None, None)
        };
        let sm_vs = nn::VarStore::new(device);
        let sm_encoder = encoder(sm_vs.root() / "sm" / "encoder", 1);
        let sm = SelfModel::new(
            sm_vs.root() / "sm",
            sm_encoder,
            arch.latent_dim,
            arch.action_dim,
            arch.sm_hidden,
            arch.horizon,
            arch.loss_classes,
        );
        if variant.frozen_encoder() {
            wm_encoder_vs.freeze();
        }
        Models {
            variant,
            profile: config.profile.clone(),
            architecture: arch,
            loss_bins: config.policy.loss_bins.clone(),
            loss_scale: config.policy.loss_scale,
            max_weight: config.transport.max_weight as f32,
            wm: WorldModel { encoder: wm_encoder, id, lf },
            sm,
            device,
            wm_encoder_vs,
            wm_id_vs,
            lf_vs,
            sm_vs,
        }
    }

    pub fn device(&self) -> Device {
        self.device
    }

    /// Encode frames [B,H,W,3] u8 (any device) with both encoders, without autograd.
    pub fn encode(&self, frames: &Tensor) -> Encoding {
        tch::no_grad(|| {
            let frames = frames.to_device(self.device);
            let lf = self.variant.has_latent_future();
            // Early fusion: the ID latent needs the window, and the LF latent is the still window's.
            let (top, wm) = if self.wm.early_fusion() && !lf {
                (None, None)
            } else {
                let (top, wm) = self.wm.encoder.forward(&frames); // [B,D], [B,L]
                (Some(top), (!self.wm.early_fusion()).then_some(wm))
            };
            let (_, sm) = self.sm.encoder.forward(&frames); // [B,Ls]
            Encoding { frame: frames, wm, wm_top: if lf { top } else { None }, sm }
        })
    }

    /// The actor's world-model loss l_s: for ID variants, L_ID of predicting masked
    /// a_{s−1} from o_{s−2}, o_{s−1}, o_s and masked a_{s−2}; for LF-SP, L_LF of predicting the top
    /// latent of o_s from those of o_{s−2}, o_{s−1} and a_{s−2}, a_{s−1}. `codes` are the encodings of
    /// o_{s−2}, o_{s−1}, o_s; `masked_actions` are [a_{s−2}, a_{s−1}] as they acted (the raw
    /// actions enter no world model; ours, see `LatentFuture`).
    pub fn step_loss(&self, codes: [&Encoding; 3], masked_actions: [&[f32]; 2]) -> f32 {
        tch::no_grad(|| {
            let row = |a: &[f32]| action_row(a, self.device); // [1,A]
            let (a_prev, a_cur) = (row(masked_actions[0]), row(masked_actions[1]));
            let loss = match &self.wm.lf {
                Some(lf) => {
                    let top = |e: &Encoding| e.wm_top.as_ref().expect("LF-SP encodings carry wm_top").shallow_clone();
                    let prediction = lf.forward(&top(codes[0]), &top(codes[1]), &a_prev, &a_cur);
                    LatentFuture::loss(&prediction, &top(codes[2]))
                }
                None if self.wm.early_fusion() => {
                    let window = Tensor::stack(&[&codes[0].frame, &codes[1].frame, &codes[2].frame], 1); // [1,3,H,W,3]
                    InverseDynamics::loss(&self.wm.id_forward(&window, &a_prev, false).0, &a_cur)
                }
                None => {
                    let z = |e: &Encoding| e.wm.as_ref().expect("late-fusion encodings carry wm").shallow_clone();
                    let logits = self.wm.id.forward(&[&z(codes[0]), &z(codes[1]), &z(codes[2])], &a_prev);
                    InverseDynamics::loss(&logits, &a_cur)
                }
            };
            loss.double_value(&[0]) as f32
        })
    }

    /// Every parameter by name (sorted), the frozen encoder included.
    pub fn named_variables(&self) -> Vec<(String, Tensor)> {
        let mut all: Vec<(String, Tensor)> = self.stores().flat_map(|vs| vs.variables()).collect();
        all.sort_by(|a, b| a.0.cmp(&b.0));
        all
    }

    /// The optimiser's parameter groups: `wm` (encoder, unless frozen, and ID head; L_ID),
    /// `lf` (L_LF) and `sm` (L_Λ). Names sorted within each group.
    pub fn param_groups(&self) -> Vec<(&'static str, Vec<(String, Tensor)>)> {
        let sorted = |vars: HashMap<String, Tensor>| {
            let mut v: Vec<_> = vars.into_iter().collect();
            v.sort_by(|a, b| a.0.cmp(&b.0));
            v
        };
        let mut wm = self.wm_id_vs.variables();
        if !self.variant.frozen_encoder() {
            wm.extend(self.wm_encoder_vs.variables());
        }
        let mut groups = vec![("wm", sorted(wm))];
        if let Some(lf) = &self.lf_vs {
            groups.push(("lf", sorted(lf.variables())));
        }
        groups.push(("sm", sorted(self.sm_vs.variables())));
        groups
    }

    fn stores(&self) -> impl Iterator<Item = &nn::VarStore> {
        [Some(&self.wm_encoder_vs), Some(&self.wm_id_vs), self.lf_vs.as_ref(), Some(&self.sm_vs)].into_iter().flatten()
    }

    /// The header every file of ours carries.
    pub(crate) fn metadata(&self, kind: &str) -> HashMap<String, String> {
        HashMap::from([
            ("format".to_string(), weights::FORMAT.to_string()),
            ("kind".to_string(), kind.to_string()),
            ("variant".to_string(), self.variant.name().to_string()),
            ("profile".to_string(), self.profile.clone()),
            ("architecture".to_string(), serde_json::to_string(&self.architecture).unwrap()),
        ])
    }

    /// The weights as safetensors bytes (names sorted; header: format, variant, profile, architecture).
    pub fn weights_to_bytes(&self) -> Vec<u8> {
        weights::to_bytes(&self.named_variables(), self.metadata("weights"))
    }

    /// Load weights written by `weights_to_bytes` (or the weights part of a trainer state). All or
    /// nothing: the bytes are parsed (a truncated or garbled blob fails here), the header checked,
    /// then every tensor's presence, shape, dtype and finiteness, and only then is anything copied.
    /// Refused weights — another format, variant or architecture, a missing, extra or misshapen
    /// tensor, a NaN or infinite value — leave the model exactly as it was.
    pub fn load_weights(&mut self, bytes: &[u8]) -> Result<(), WeightsError> {
        weights::load_into(&self.named_variables(), bytes, super::optim::PREFIX, self.max_weight, |metadata| self.check_metadata(metadata))
    }

    pub(crate) fn check_header(&self, file: &WeightsFile) -> Result<(), WeightsError> {
        self.check_metadata(&file.metadata)
    }

    fn check_metadata(&self, metadata: &HashMap<String, String>) -> Result<(), WeightsError> {
        let meta = |key: &'static str| metadata.get(key).map(String::as_str).ok_or(WeightsError::MissingMetadata(key));
        let format = meta("format")?;
        if format != weights::FORMAT {
            return Err(WeightsError::FormatVersion { expected: weights::FORMAT.into(), found: format.into() });
        }
        let variant = meta("variant")?;
        if variant != self.variant.name() {
            return Err(WeightsError::Variant { expected: self.variant.name().into(), found: variant.into() });
        }
        let theirs: Architecture = serde_json::from_str(meta("architecture")?)
            .map_err(|e| WeightsError::Architecture(format!("unreadable architecture entry: {e}")))?;
        let differences = self.architecture.differences(&theirs);
        if !differences.is_empty() {
            return Err(WeightsError::Architecture(differences.join("; ")));
        }
        Ok(())
    }
}

/// A [1,A] f32 tensor on `device` from an action slice.
pub(crate) fn action_row(a: &[f32], device: Device) -> Tensor {
    Tensor::from_slice(a).view([1, -1]).to_kind(Kind::Float).to_device(device)
}
