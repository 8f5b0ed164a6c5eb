//! The convolutional encoder shared in design by the world model and the self-model (each has its
//! own weights): 12 conv layers (3×3, padding 1, ReLU), a 2-stride max-pool after every other layer,
//! one fully connected layer to the latent (paper, supplement "Model architectures").

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use protocol::config::ConvInit;

/// How an encoder is built beyond its channel list.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EncoderOptions {
    /// Cap on the max-pools (None: one after every other layer, the paper's).
    pub max_pools: Option<i64>,
    /// How the conv weights are drawn.
    pub init: ConvInit,
    /// Frames stacked on the channel axis per input: 1, or 3 for an early-fusion ID encoder.
    pub frames_in: i64,
}

/// Xavier-uniform (Glorot) for a weight of shape [out, in, k...] (paper: Xavier initialisation);
/// tch's default is Kaiming, so every layer of ours names its init.
pub(crate) fn xavier(dims: &[i64]) -> nn::Init {
    let receptive: i64 = dims[2..].iter().product();
    let (fan_out, fan_in) = (dims[0] * receptive, dims[1] * receptive);
    let bound = (6.0 / (fan_in + fan_out) as f64).sqrt();
    nn::Init::Uniform { lo: -bound, up: bound }
}

/// He (Kaiming) uniform for a ReLU layer's weight [out, in, k...]: variance 2 / fan_in.
fn kaiming(dims: &[i64]) -> nn::Init {
    let fan_in: i64 = dims[1..].iter().product();
    let bound = (6.0 / fan_in as f64).sqrt();
    nn::Init::Uniform { lo: -bound, up: bound }
}

/// A fully connected layer with Xavier weights and zero biases.
pub(crate) fn linear(p: nn::Path, inputs: i64, outputs: i64) -> nn::Linear {
    let config = nn::LinearConfig { ws_init: xavier(&[outputs, inputs]), bs_init: Some(nn::Init::Const(0.0)), bias: true };
    nn::linear(p, inputs, outputs, config)
}

/// The same tensor [N,C,H,W] with its values laid out channels-last ([N,H,W,C] in memory).
fn channels_last(x: &Tensor) -> Tensor {
    x.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

/// Maps of at least this many pixels are pooled by `max_pool_2x2`'s three `maximum`s; below it
/// their fixed cost is more than libtorch's pool (measured on one thread, batch of one: 16×16 maps
/// 0.7×, 8×8 1.7×).
const PAIRWISE_POOL_MIN_PIXELS: i64 = 16 * 16;

/// A 2×2, stride-2 max-pool with `ceil_mode`. Without autograd, on even sides of at least
/// `PAIRWISE_POOL_MIN_PIXELS`, it is the maximum of the four strided quarter maps, taken in three
/// elementwise `maximum`s: the same values bit for bit (a max is exact; NaN stays NaN), and
/// libtorch's pool, which also computes the indices a backward would need, took 2–7× as long
/// (one thread: one 8×64×64 map channels-last 45 against 14 µs, a batch of 32 1,693 against
/// 239 µs). With autograd it stays libtorch's pool, whose gradient goes to one maximum where
/// `maximum`'s would split among ties.
pub(crate) fn max_pool_2x2(x: &Tensor) -> Tensor {
    let size = x.size(); // [N,C,h,w]
    let (h, w) = (size[2], size[3]);
    if x.requires_grad() || h % 2 != 0 || w % 2 != 0 || h * w < PAIRWISE_POOL_MIN_PIXELS {
        return x.max_pool2d([2, 2], [2, 2], [0, 0], [1, 1], true);
    }
    let rows = x.slice(2, 0, h, 2).maximum(&x.slice(2, 1, h, 2)); // [N,C,h/2,w]
    rows.slice(3, 0, w, 2).maximum(&rows.slice(3, 1, w, 2)) // [N,C,h/2,w/2]
}

/// Spatial size after one 2×2, stride-2 max-pool with `ceil_mode` (so a 1-pixel map stays 1).
fn pooled(side: i64) -> i64 {
    (side + 1) / 2
}

#[derive(Debug)]
pub struct Encoder {
    convs: Vec<nn::Conv2D>,
    /// Max-pools applied at most (None: after every other layer, as the paper).
    max_pools: Option<i64>,
    fc: nn::Linear,
    /// Flattened size of the top conv layer (after its pool): the LF latent space.
    top_dim: i64,
    frames_in: i64,
}

impl Encoder {
    /// `channels` has one entry per conv layer; frames are `height`×`width` RGB.
    pub fn new(p: nn::Path, channels: &[i64], latent_dim: i64, height: i64, width: i64, options: EncoderOptions) -> Encoder {
        let EncoderOptions { max_pools, init, frames_in } = options;
        let frames_in = frames_in.max(1);
        let mut convs = Vec::with_capacity(channels.len());
        let (mut h, mut w, mut cin) = (height, width, 3 * frames_in);
        for (i, &cout) in channels.iter().enumerate() {
            let config = nn::ConvConfig {
                padding: 1,
                ws_init: match init {
                    ConvInit::Xavier => xavier(&[cout, cin, 3, 3]),
                    ConvInit::Kaiming => kaiming(&[cout, cin, 3, 3]),
                },
                bs_init: nn::Init::Const(0.0),
                ..Default::default()
            };
            convs.push(nn::conv2d(&p / format!("conv{i}"), cin, cout, 3, config));
            if Self::pools_after(i, max_pools) {
                (h, w) = (pooled(h), pooled(w));
            }
            cin = cout;
        }
        let top_dim = cin * h * w;
        let fc = linear(&p / "fc", top_dim, latent_dim);
        Encoder { convs, max_pools, fc, top_dim, frames_in }
    }

    /// Every other layer (the 2nd, 4th, ...) is followed by a max-pool, up to `max_pools` of them.
    fn pools_after(layer: usize, max_pools: Option<i64>) -> bool {
        layer % 2 == 1 && max_pools.is_none_or(|m| (layer as i64 / 2) < m)
    }

    pub fn top_dim(&self) -> i64 {
        self.top_dim
    }

    /// Frames stacked per input (1, or 3 for early fusion).
    pub fn frames_in(&self) -> i64 {
        self.frames_in
    }

    /// u8 frames [N,H,W,3], or windows [N,k,H,W,3] with k = `frames_in`, → float [N,3k,H,W] in
    /// [0, 1], channel index 3·frame + colour. The values are laid out channels-last in memory
    /// ([N,H,W,3k], viewed as NCHW): libtorch then runs the stack's convs, ReLUs and pools on that
    /// layout, which is what oneDNN's convolutions and the CPU max-pool are fast on (the convs it
    /// sends to im2col excepted, see `takes_im2col`). The same
    /// values as the contiguous NCHW layout (logical indexing does not change with strides); only
    /// the order of the convolutions' sums does, within the PyTorch parity check's 1e-4. Measured
    /// on the cpu profile, one thread, old and new binaries alternated: a learner update at batch 32
    /// 157 → 109 ms (0.70×; the stock NCHW max-pool alone was a tenth of it), the early-fusion
    /// window's loss 0.79× (notes/performance.md). A multi-frame encoder given
    /// single frames sees each as a still window (the frame k times).
    pub fn preprocess(&self, frames: &Tensor) -> Tensor {
        let size = frames.size();
        let windows = if size.len() == 4 {
            frames.unsqueeze(1).expand([size[0], self.frames_in, size[1], size[2], size[3]], false)
        } else {
            frames.shallow_clone()
        }; // [N,k,H,W,3]
        let s = windows.size();
        assert_eq!(s[1], self.frames_in, "encoder takes {} frames per input, got {:?}", self.frames_in, s);
        let (n, k, h, w) = (s[0], s[1], s[2], s[3]);
        let nhwc = if k == 1 {
            windows.reshape([n, h, w, 3]) // a view
        } else {
            // Through the planar layout: two u8 copies whose inner loops run along a row of pixels
            // and over the 3k channels. One permute to [N,H,W,k,3] runs libtorch's copy in loops
            // of 3 bytes: 3.0 against 1.25 ms for the learner's 32 windows at 64×64 (5% of its
            // update), the same bytes.
            let planar = windows.permute([0, 1, 4, 2, 3]).contiguous().view([n, 3 * k, h, w]); // [N,3k,H,W]
            planar.permute([0, 2, 3, 1]).contiguous() // [N,H,W,3k]
        };
        let nhwc = nhwc.to_kind(Kind::Float) / 255.0; // [N,H,W,3k]
        nhwc.permute([0, 3, 1, 2]) // [N,3k,H,W], channels-last strides
    }

    /// Whether libtorch runs a 3×3 conv of this input through its im2col kernel rather than oneDNN:
    /// a single input of fewer than 20,480 values (its heuristic in `ConvParams::use_mkldnn`). In
    /// the actor's batch of one that is the RGB frame at 64×64 and every layer after the first
    /// pool. That kernel is slow on channels-last input (the encode of one frame took 1.08× the
    /// all-contiguous time; its copies in and out were 11% of an actor step), so such a conv runs
    /// on the contiguous layout and oneDNN's convs on channels-last. Measured against the first
    /// layer alone contiguous (the rule before it), in one process alternated: the encode and the
    /// world-model loss of one step 0.93–0.96× (notes/performance.md).
    fn takes_im2col(x: &Tensor) -> bool {
        x.size()[0] == 1 && x.numel() < 20_480
    }

    /// Conv stack on preprocessed input; calls `each` with every conv layer's output (after ReLU
    /// and, where there is one, the pool). Returns the top conv map [N,C,h,w].
    fn convs(&self, x: &Tensor, mut each: impl FnMut(&Tensor)) -> Tensor {
        let mut x = x.shallow_clone();
        for (i, conv) in self.convs.iter().enumerate() {
            // ReLU in place: the conv output is ours alone, and conv's backward needs only its
            // input, so training is unchanged; one [N,C_i,h,w] buffer fewer per layer.
            // Each conv gets the layout its kernel is fast on (see `takes_im2col`); a no-op when
            // the input already has it, so a batch of the learner's runs channels-last throughout.
            let input = if Self::takes_im2col(&x) { x.contiguous() } else { channels_last(&x) };
            let mut y = conv.forward(&input);
            let _ = y.relu_();
            x = y; // [N,C_i,h,w]
            if Self::pools_after(i, self.max_pools) {
                x = max_pool_2x2(&x); // [N,C_i,ceil(h/2),ceil(w/2)]
            }
            each(&x);
        }
        x
    }

    /// u8 frames [N,H,W,3] or windows [N,k,H,W,3] (see `preprocess`) → (top conv layer flattened
    /// [N,top_dim], latent [N,latent_dim]).
    pub fn forward(&self, frames: &Tensor) -> (Tensor, Tensor) {
        let x = self.preprocess(frames); // [N,3k,H,W]
        let top = self.convs(&x, |_| {}).flatten(1, -1); // [N,top_dim]
        let latent = self.fc.forward(&top); // [N,latent_dim]
        (top, latent)
    }

    /// Every layer's activations for the transfer probes: the 12 conv maps [N,C_i,h_i,w_i], then the
    /// latent [N,latent_dim].
    pub fn forward_all(&self, frames: &Tensor) -> Vec<Tensor> {
        let x = self.preprocess(frames);
        let mut layers = Vec::with_capacity(self.convs.len() + 1);
        let top = self.convs(&x, |t| layers.push(t.shallow_clone()));
        layers.push(self.fc.forward(&top.flatten(1, -1)));
        layers
    }
}
