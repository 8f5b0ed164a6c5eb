//! The sections of a `Config`. Defaults are the paper's numbers (its main text and supplement); where
//! the paper is silent the default is ours and the comment says why.

use serde::{Deserialize, Serialize};

use super::choices::*;

/// The five agents of the paper's Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
pub enum Variant {
    /// Inverse-dynamics world model, self-model policy.
    #[default]
    #[serde(rename = "ID-SP")]
    IdSp,
    /// Latent-future world model (ID as auxiliary), self-model policy.
    #[serde(rename = "LF-SP")]
    LfSp,
    /// Inverse dynamics, random policy.
    #[serde(rename = "ID-RP")]
    IdRp,
    /// Inverse dynamics with the WM encoder frozen at its random init, self-model policy.
    #[serde(rename = "IDRW-SP")]
    IdrwSp,
    /// Frozen random WM encoder, random policy.
    #[serde(rename = "IDRW-RP")]
    IdrwRp,
}

impl Variant {
    pub const ALL: [Variant; 5] = [Variant::IdSp, Variant::LfSp, Variant::IdRp, Variant::IdrwSp, Variant::IdrwRp];

    pub fn name(self) -> &'static str {
        match self {
            Variant::IdSp => "ID-SP",
            Variant::LfSp => "LF-SP",
            Variant::IdRp => "ID-RP",
            Variant::IdrwSp => "IDRW-SP",
            Variant::IdrwRp => "IDRW-RP",
        }
    }
    /// The self-model chooses actions (otherwise the policy is uniform random).
    pub fn uses_self_model_policy(self) -> bool {
        matches!(self, Variant::IdSp | Variant::LfSp | Variant::IdrwSp)
    }
    /// The world model has a latent-future head whose loss the self-model predicts.
    pub fn has_latent_future(self) -> bool {
        self == Variant::LfSp
    }
    /// The WM encoder stays at its random initialisation; only its heads learn.
    pub fn frozen_encoder(self) -> bool {
        matches!(self, Variant::IdrwSp | Variant::IdrwRp)
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Variant {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Variant::ALL
            .into_iter()
            .find(|v| v.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("unknown variant `{s}`; expected one of ID-SP, LF-SP, ID-RP, IDRW-SP, IDRW-RP"))
    }
}

/// The simulated room, the agent and its camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlayroomConfig {
    /// Side of the square room in metres (paper: 10; the supplement's small room: 5).
    pub room_size: f32,
    /// Wall height in metres (ours: tall enough to fill the top of the view near a wall).
    pub wall_height: f32,
    /// Brick length of the walls' texture in metres; 0 (the default, ours) draws each wall one flat
    /// colour, where turning close to a wall changes almost nothing in the frame. The authors'
    /// scenes drew random materials on their walls.
    pub wall_texture: f32,
    /// Objects in the room, and object slots in the action (1 or 2).
    pub n_objects: usize,
    /// Rendered frame height and width in pixels (paper code: 128×170).
    pub image_height: u32,
    pub image_width: u32,
    /// Agent sphere radius in metres (ours).
    pub agent_radius: f32,
    /// Camera pitch, degrees; negative looks down so objects near the agent are in view (ours).
    pub camera_pitch_deg: f32,
    /// Vertical field of view, degrees (ours).
    pub camera_fov_deg: f32,
    /// Full-scale forward speed, m/s (ours: a full step visibly changes even a 64×64 view).
    pub v_max: f32,
    /// Full-scale yaw rate, degrees per second (ours).
    pub omega_max_deg: f32,
    /// Full-scale force per axis on an object, newtons (ours: a full push moves 1 kg about a metre).
    pub f_max: f32,
    /// Full-scale torque per axis on an object, newton-metres (ours: a visible spin in one step).
    pub tau_max: f32,
    /// Whose axes a push's (f_x, f_y, f_z) and (τ_x, τ_y, τ_z) are along: the room's (ours, the
    /// default) or the agent's, as the authors' code sends them (`use_absolute_coordinates: False`).
    pub push_frame: PushFrame,
    /// Where a push's force acts on the object: its centre of mass (ours, the default) or the point
    /// of its surface seen at its pixel centroid, as in the authors' code.
    pub push_point: PushPoint,
    /// Interaction distance δ in metres: objects farther away are never actionable (paper: 2).
    pub delta: f32,
    /// Visible pixels an object needs to count as in view (ours).
    pub min_visible_pixels: u32,
    /// Simulated seconds per env step (ours: 0.1 s) ...
    pub step_seconds: f32,
    /// ... integrated in this many physics substeps (ours: 6, i.e. 1/60 s).
    pub substeps: u32,
    /// Scene length bounds in steps; each scene draws its length uniformly from [min, max) (paper).
    pub scene_length_min: u64,
    pub scene_length_max: u64,
    /// Give actor k the fixed shape k mod 16 at every reset (the per-shape experiment).
    pub fixed_shape_per_actor: bool,
    /// Coulomb friction coefficient of objects, floor and walls (ours: with f_max it sets how far a
    /// full push slides a 1 kg object).
    pub friction: f32,
    /// Linear and angular velocity damping of objects, 1/s (ours: the angular one stops round shapes
    /// from rolling across the whole room after a push).
    pub object_linear_damping: f32,
    pub object_angular_damping: f32,
    /// Which wgpu backend draws the frames (ours: `vulkan`, lavapipe on a CPU). `gl` draws the same
    /// pixels with the same Mesa rasteriser (llvmpipe) through OpenGL, on the calling thread:
    /// lavapipe runs every submit on its queue's submit thread (Mesa starts one for every queue;
    /// 22.3 and 25.0 measured), so each frame hands the core to that thread and back, and among 16
    /// actors on two cores the core often goes to another actor instead (perf sched: 2.0 switches
    /// between processes per env step, 0.74 with `gl`; alternated 16-actor runs: `gl` 1.07-1.20x
    /// the updates/s, bench.sh's renderer section; notes/performance.md, "The renderer"). The
    /// frames are the same bytes (a test renders seeded scenes through both); `WGPU_BACKEND`
    /// overrides either. The default is Vulkan, a GPU's own driver where there is one (the paper
    /// profile); the cpu profile chooses `gl`, the faster of the two on a CPU.
    pub render_backend: RenderBackend,
}

impl Default for PlayroomConfig {
    fn default() -> Self {
        PlayroomConfig {
            room_size: 10.0,
            wall_height: 3.0,
            wall_texture: 0.0,
            n_objects: 1,
            image_height: 128,
            image_width: 170,
            agent_radius: 0.3,
            camera_pitch_deg: -20.0,
            camera_fov_deg: 60.0,
            v_max: 2.0,
            omega_max_deg: 180.0,
            f_max: 30.0,
            tau_max: 1.0,
            push_frame: PushFrame::World,
            push_point: PushPoint::Centre,
            delta: 2.0,
            min_visible_pixels: 4,
            step_seconds: 0.1,
            substeps: 6,
            scene_length_min: 1 << 13,
            scene_length_max: 1 << 15,
            fixed_shape_per_actor: false,
            friction: 0.5,
            object_linear_damping: 0.1,
            object_angular_damping: 1.0,
            render_backend: RenderBackend::Vulkan,
        }
    }
}

/// Network sizes and the variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Which of the five agents to train.
    pub variant: Variant,
    /// Output channels of each conv layer of an encoder, one entry per layer (paper: 12 layers,
    /// a 2-stride max-pool after every other one).
    pub encoder_channels: Vec<i64>,
    /// Stop after this many max-pools (absent: a pool after every other layer, the paper's). Six
    /// pools leave 64×64 frames a 1×1 top layer, where where-things-are — what ego-motion is read
    /// from — has to survive in the channels alone; a cap keeps a spatial map (ours, optional).
    pub max_pools: Option<usize>,
    /// How fresh conv weights are drawn: `xavier` (the paper's) or `kaiming` (He et al.; keeps the
    /// activations' scale through a deep plain ReLU stack, where Xavier halves it per layer).
    pub conv_init: ConvInit,
    /// How the ID world model fuses its frames (`late`: the paper's, `early`: ours). Measured on the
    /// cpu profile (results/cpu/findings.md): late fusion stays at the majority class on ego-motion
    /// for thousands of updates, early fusion leaves it within a few hundred.
    pub id_fusion: Fusion,
    /// Width of the encoder's fully connected output (ours).
    pub latent_dim: i64,
    /// Hidden width of the ID world model's 2-layer MLP (ours).
    pub id_hidden: i64,
    /// Hidden width of the LF world model's MLP (ours).
    pub lf_hidden: i64,
    /// Hidden width of the self-model's shared (action-free) MLP and of its action MLP (ours).
    pub sm_hidden: i64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        let mut channels = vec![32; 4];
        channels.extend([64; 4]);
        channels.extend([96; 4]);
        ModelConfig {
            variant: Variant::IdSp,
            encoder_channels: channels,
            max_pools: None,
            conv_init: ConvInit::Xavier,
            id_fusion: Fusion::Late,
            latent_dim: 256,
            id_hidden: 256,
            lf_hidden: 256,
            sm_hidden: 256,
        }
    }
}

/// How an actor chooses actions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    /// Candidate actions sampled per decision, K (paper: 1000).
    pub candidates: usize,
    /// Self-model horizon T: heads predicting the loss bins of the next T steps (paper: 5 or 40).
    pub horizon: usize,
    /// Boltzmann inverse temperature β (ours: start at 1 and tune).
    pub beta: f64,
    /// Loss-bin thresholds C, strictly increasing (paper 1-object ID-SP: {0.28}).
    pub loss_bins: Vec<f64>,
    /// The unit of C: `absolute` (the paper's) or `batch_median` (multiples of the batch's median
    /// recorded loss; for a world model whose loss scale drifts, as LF's does).
    pub loss_scale: LossScale,
    /// Device for the actor's inference copies: `cpu`, `cuda` or `cuda:N`.
    pub device: String,
    /// libtorch intra-op threads per actor (ours: 1, one core per actor process).
    pub threads: usize,
    /// Nice increment an actor process gives itself at start, 0–19 (ours: 10). The learner is the
    /// one serial stage: at equal priority 16 actors share the cores with it thread by thread, it
    /// ran at 46% of a core, and whenever every actor then waited for credits a core stood idle
    /// (13% of the machine). With actors at nice 10 the learner runs when it has a batch and the
    /// actors fill every other cycle: 3.63 -> 4.15 updates/s on 2 cores, same run
    /// (notes/performance.md). A machine with cores to spare loses nothing by it.
    pub nice: i32,
    /// Time slice an actor asks the scheduler for, in ms (ours: 20; 0 keeps the kernel's default,
    /// 1.5 ms on 2 cores; kernels before 6.12 ignore it). One contribution is 3 steps of 4–5 ms:
    /// with the default slice each step was cut about twice and resumed with cold caches. Same
    /// command, A/B on an idle machine: 5.26, 5.50 -> 5.78, 5.83 updates/s (1.08x); 50 and 100 ms
    /// gained nothing over 20 (notes/performance.md). Only the calling thread's turns get
    /// longer; its share of the cores is still set by `nice`.
    pub slice_ms: u32,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        PolicyConfig {
            candidates: 1000,
            horizon: 5,
            beta: 1.0,
            loss_bins: vec![0.28],
            loss_scale: LossScale::Absolute,
            device: "cpu".into(),
            threads: 1,
            nice: 10,
            slice_ms: 20,
        }
    }
}

/// The learner's loop (supplement "Training details").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingConfig {
    /// Actor processes feeding the learner, N_e (paper: 16). `launch.sh --actors N` sets it.
    pub actors: usize,
    /// Slices per update (paper: 32, two from each of 16 actors).
    pub batch_size: usize,
    /// Env steps an actor takes between contributions (paper: 3).
    pub gather_per_batch: usize,
    /// Steps held in each actor's history (paper: 250).
    pub history_len: usize,
    /// Adam learning rate (paper: 1e-4).
    pub learning_rate: f64,
    /// The self-model's own Adam learning rate (unset: `learning_rate`, as in the paper, which
    /// gives one rate for everything). A step size that moves the self-model faster than the
    /// losses it predicts change is one candidate cause of play that comes and goes.
    pub self_model_learning_rate: Option<f64>,
    /// Element-wise gradient clip (authors' code: ±1).
    pub grad_clip: f64,
    /// Updates between atomic checkpoints (ours).
    pub checkpoint_every: u64,
    /// Also checkpoint when this many seconds have passed since the last checkpoint (ours: 60), so
    /// a learner crash costs at most a minute of training whatever the update rate; 0 turns it off.
    pub checkpoint_seconds: u64,
    /// Checkpoints kept in the run directory, newest first; 0 keeps every one (the reproduction
    /// evaluates the saved checkpoints afterwards to draw validation curves).
    pub keep_checkpoints: usize,
    /// Updates between weight broadcasts (ours: every update, so policy lag stays small).
    pub broadcast_every: u64,
    /// Stop after this many updates; absent means run until stopped.
    pub max_updates: Option<u64>,
    /// Base seed: the learner's initialisation, and with the actor id and the policy_version an
    /// actor starts at, every actor's scenes (actor/src/actor_loop/seeds.rs).
    pub seed: u64,
    /// Device for the learner's models: `cpu`, `cuda` or `cuda:N`.
    pub device: String,
    /// libtorch intra-op threads for the learner.
    pub threads: usize,
    /// Time slice the learner's training thread asks the scheduler for, in ms (ours: 20; 0 keeps
    /// the kernel's default, 1.5 ms on 2 cores; see `policy.slice_ms`). With the default the
    /// learner, sharing its core with nice-10 actors, was cut 140-180 times a second, each time
    /// resuming a 100-ms update on caches an actor had refilled. Measured with
    /// `scripts/bench_pipeline.py` (parts timed inside the run, so the host's drift cancels), 16
    /// actors, cpu profile, alternated: pipeline efficiency 0.886, 0.887, 0.849 -> 0.983, 0.990,
    /// 0.928, 0.951 (1.09-1.12x); 100 ms gave 0.995 once (notes/performance.md). Launches timed
    /// minutes apart could not tell this from the host's drift.
    pub slice_ms: u32,
}

impl Default for TrainingConfig {
    fn default() -> Self {
        TrainingConfig {
            actors: 16,
            batch_size: 32,
            gather_per_batch: 3,
            history_len: 250,
            learning_rate: 1e-4,
            self_model_learning_rate: None,
            grad_clip: 1.0,
            checkpoint_every: 1000,
            checkpoint_seconds: 60,
            keep_checkpoints: 3,
            broadcast_every: 1,
            max_updates: None,
            seed: 0,
            device: "cpu".into(),
            threads: 1,
            slice_ms: 20,
        }
    }
}

/// iceoryx2 services between actors and the learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransportConfig {
    /// Prefix of every service name, so two runs on one machine can coexist.
    pub service_prefix: String,
    /// Contributions an actor may have published and not yet consumed (ours: 2 keeps the paper's
    /// 48 env steps per update at 16 actors while hiding one update of latency).
    pub max_in_flight: usize,
    /// Capacity of the services in actor processes; restarts need headroom above `training.actors`.
    pub max_actors: usize,
    /// How often the learner looks for dead actor processes, milliseconds.
    pub dead_node_check_ms: u64,
    /// An actor whose credits have not moved for this long writes its contributions in flight off
    /// and sends again (ours: 30 s, above the learner's validation pauses of 13-20 s on the cpu
    /// profile). Only a bridge or network failure between hosts loses contributions; a write-off
    /// that was only a delay costs a few extra queued slices, since credits count by contribution.
    pub credit_timeout_ms: u64,
    /// A slice from a new incarnation of an actor id is refused while the old incarnation is
    /// alive: its iceoryx2 node is still up, or (for a remote actor, which has no node here) it
    /// sent a slice within this many milliseconds (ours: 10 s, far above an honest actor's gap
    /// between contributions and below any restart a user would wait for). So a second publisher
    /// cannot take over a live actor's credits.
    pub takeover_ms: u64,
    /// Contributions the learner queues per actor at most (ours: 4, twice max_in_flight, so the
    /// credit write-offs of a network outage fit); older slices are dropped first and counted in
    /// metrics.csv `slices_dropped`. Bounds the learner's memory and the policy lag whatever a
    /// publisher sends.
    pub max_queued_contributions: usize,
    /// The largest world-model loss a slice may carry (ours: 1000). An honest per-step loss stays
    /// near the chance loss (ID: ln 3 = 1.1 per action dimension; the loss bins C are ~0.3);
    /// anything 1000x above it is a broken or hostile actor, and is refused before it reaches the
    /// self-model's targets.
    pub max_loss: f64,
    /// The largest |weight| a broadcast may carry (ours: 1000). Trained weights stay near 1 (the
    /// largest in a 40,000-update ID-SP run: 1.8; LF-SP's: 1.4): a finite blob far beyond that
    /// (every weight 3e38) cannot come from training, and acting on it makes every loss
    /// non-finite. Actors refuse such a blob, and the learner refuses to broadcast or checkpoint it.
    pub max_weight: f64,
}

impl Default for TransportConfig {
    fn default() -> Self {
        TransportConfig {
            service_prefix: "playroom".into(),
            max_in_flight: 2,
            max_actors: 64,
            dead_node_check_ms: 1000,
            credit_timeout_ms: 30_000,
            takeover_ms: 10_000,
            max_queued_contributions: 4,
            max_loss: 1000.0,
            max_weight: 1000.0,
        }
    }
}

/// Validation sets, transfer probes and reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationConfig {
    /// Updates between evaluations on the ID validation sets (paper: 1000).
    pub validate_every: u64,
    /// Examples in the easy and hard ID validation sets (paper: 4800 each).
    pub val_easy: usize,
    pub val_hard: usize,
    /// Transfer-set splits (paper: 16000 / 8000 / 8000).
    pub transfer_train: usize,
    pub transfer_val: usize,
    pub transfer_test: usize,
    /// Where datasets are written and read.
    pub dataset_dir: String,
    /// Conv feature maps are average-pooled to at most this side before probing (ours).
    pub probe_pool: usize,
    /// Elastic-net penalty strengths tried on the validation split, increasing.
    pub probe_alphas: Vec<f64>,
    /// Elastic-net L1 ratio.
    pub probe_l1_ratio: f64,
    /// Seed of the dataset generators.
    pub dataset_seed: u64,
    /// The learner appends, per received slice, the recorded loss l_{t+1} and whether o_t is a play
    /// state to `losses.csv` in its run directory: the data `learner calibrate` proposes C from.
    /// Off by default: it grows by one line per slice.
    pub record_losses: bool,
    /// Steps of one dataset episode: a reset, then a random policy for this many steps (ours;
    /// short episodes give many scenes per set).
    pub dataset_episode_steps: u64,
    /// A dataset takes at most one example per this many steps of one episode, so neighbouring
    /// near-identical frames do not fill a set (ours).
    pub dataset_stride: u64,
}

impl Default for EvaluationConfig {
    fn default() -> Self {
        EvaluationConfig {
            validate_every: 1000,
            val_easy: 4800,
            val_hard: 4800,
            transfer_train: 16000,
            transfer_val: 8000,
            transfer_test: 8000,
            dataset_dir: "data".into(),
            probe_pool: 4,
            probe_alphas: vec![1e-4, 1e-3, 1e-2, 1e-1],
            probe_l1_ratio: 0.5,
            dataset_seed: 12345,
            record_losses: false,
            dataset_episode_steps: 32,
            dataset_stride: 4,
        }
    }
}

/// Actors on other hosts (deploy/bridge): the zenoh side of each host's bridge. One host runs the
/// learner and its bridge listens; every actor host's bridge connects to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// zenoh key prefix of the bridged services: `<prefix>/history`, `/weights`, `/progress`,
    /// `/latest/*`. Two runs on one network need two prefixes.
    pub topic_prefix: String,
    /// zenoh endpoints the learner host's bridge listens on. Loopback by default: opening a port
    /// to the network is a decision (deploy/README.md names the firewall port).
    pub listen: Vec<String>,
    /// zenoh endpoints an actor host's bridge connects to (`launch.sh --connect` sets this).
    pub connect: Vec<String>,
    /// TLS (for `tls/` endpoints): PEM paths, empty = unset. The CA that signed the other side.
    pub tls_root_ca: String,
    /// This side's certificate and private key (the listener's; the connector's with mutual TLS).
    pub tls_certificate: String,
    pub tls_private_key: String,
    /// Require client certificates on the listener (mutual TLS).
    pub tls_mutual: bool,
    /// zenoh user/password authentication: this side's user and password, empty = off.
    pub auth_user: String,
    pub auth_password: String,
    /// The listener's `user:password` lines; when set, only those users may connect.
    pub auth_dictionary_file: String,
    /// An actor host's bridge asks the learner's for the newest weights and credits when it has
    /// heard nothing for this long (ours: 1 s; also how a restarted bridge catches up at once).
    pub refresh_ms: u64,
    /// Let a learner host's bridge listen on a non-loopback endpoint without TLS or user/password.
    /// Off: anyone who reaches the port could feed the learner slices or read its weights.
    pub insecure: bool,
    /// zenoh gossip scouting (peers telling each other about further peers). Off: a bridge talks
    /// only to the endpoints it was given.
    pub gossip: bool,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        NetworkConfig {
            topic_prefix: "playroom".into(),
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: Vec::new(),
            tls_root_ca: String::new(),
            tls_certificate: String::new(),
            tls_private_key: String::new(),
            tls_mutual: false,
            auth_user: String::new(),
            auth_password: String::new(),
            auth_dictionary_file: String::new(),
            refresh_ms: 1000,
            insecure: false,
            gossip: false,
        }
    }
}
