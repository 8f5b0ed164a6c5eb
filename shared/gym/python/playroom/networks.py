"""The Playroom networks in PyTorch, mirroring shared/model/src/ layer for layer and name for name,
so weights exported by the Rust code (safetensors) load with `load_state_dict` as they are.
Used by `playroom.agent` (acting), scripts/check_weights.py (parity) and scripts/bench_pytorch.py
(speed). Imports torch only: the environments do not need it."""

import torch
from torch import nn
import torch.nn.functional as F


class Encoder(nn.Module):
    """12 conv 3x3 (padding 1) + ReLU, 2x2/2 max-pool (ceil mode) after every other layer (up to
    `max_pools`), one FC. `frames_in` = 3: an early-fusion encoder of stacked windows; single frames
    enter it as still windows (the frame three times), as in shared/model/src/encoder.rs."""

    def __init__(self, channels, latent_dim, height, width, max_pools=None, frames_in=1):
        super().__init__()
        layers, cin, h, w = {}, 3 * frames_in, height, width
        self.pools = [i % 2 == 1 and (max_pools is None or i // 2 < max_pools) for i in range(len(channels))]
        for i, cout in enumerate(channels):
            layers[f"conv{i}"] = nn.Conv2d(cin, cout, 3, padding=1)
            if self.pools[i]:
                h, w = (h + 1) // 2, (w + 1) // 2
            cin = cout
        for name, layer in layers.items():
            self.add_module(name, layer)
        self.n, self.frames_in = len(channels), frames_in
        # Lay activations out channels-last, as shared/model/src/encoder.rs does (same values; for
        # bench_pytorch.py --channels-last, so our layout can be compared with PyTorch's on it).
        self.channels_last = False
        self.top_dim = cin * h * w
        self.fc = nn.Linear(self.top_dim, latent_dim)

    def forward(self, frames_u8):
        """u8 [N,H,W,3] or windows [N,k,H,W,3] -> (top conv flattened [N,D], latent [N,L])."""
        if frames_u8.dim() == 4:
            frames_u8 = frames_u8.unsqueeze(1).expand(-1, self.frames_in, -1, -1, -1)
        N, k, H, W, _ = frames_u8.shape
        if self.channels_last:
            # [N,H,W,3k] in memory, viewed as NCHW: one copy, as ours makes.
            x = (frames_u8.permute(0, 2, 3, 1, 4).reshape(N, H, W, 3 * k).float() / 255.0).permute(0, 3, 1, 2)
        else:
            x = frames_u8.permute(0, 1, 4, 2, 3).reshape(N, 3 * k, H, W).float().contiguous() / 255.0
        for i in range(self.n):
            x = F.relu(getattr(self, f"conv{i}")(x))
            if self.pools[i]:
                x = F.max_pool2d(x, 2, 2, ceil_mode=True)
        top = x.flatten(1)
        return top, self.fc(top)


def mlp(inputs, hidden, outputs):
    return nn.ModuleDict({"fc0": nn.Linear(inputs, hidden), "fc1": nn.Linear(hidden, hidden), "out": nn.Linear(hidden, outputs)})


def run_mlp(m, x):
    return m["out"](F.relu(m["fc1"](F.relu(m["fc0"](x)))))


class Models(nn.Module):
    """wm.encoder, wm.id, lf (LF-SP), sm.{encoder,shared,act0,act1,heads}; `arch` is the JSON
    `architecture` entry of a Rust weights file."""

    def __init__(self, arch, latent_future):
        super().__init__()
        L, A = arch["latent_dim"], arch["action_dim"]
        H, W = arch["image_height"], arch["image_width"]
        self.A, self.T, self.C = A, arch["horizon"], arch["loss_classes"]
        pools = arch.get("max_pools")
        self.early = arch.get("id_fusion", "late") == "early"
        self.wm = nn.Module()
        self.wm.encoder = Encoder(arch["encoder_channels"], L, H, W, pools, 3 if self.early else 1)
        self.wm.id = mlp((1 if self.early else 3) * L + A, arch["id_hidden"], 3 * A)
        D = self.wm.encoder.top_dim
        self.lf = mlp(2 * D + 2 * A, arch["lf_hidden"], D) if latent_future else None
        S = arch["sm_hidden"]
        self.sm = nn.Module()
        self.sm.encoder = Encoder(arch["encoder_channels"], L, H, W, pools)
        self.sm.shared = nn.Linear(2 * L, S)
        self.sm.act0 = nn.Linear(S + A, S)
        self.sm.act1 = nn.Linear(S, S)
        self.sm.heads = nn.Linear(S, self.T * self.C)

    def losses(self, frames, actions, masked, recorded, bins, frozen_encoder=False):
        """The learner's three losses (batch means), as shared/model/src/trainer.rs computes them."""
        B = frames.shape[0]
        a_prev, a_cur = masked[:, 0], masked[:, 1]
        with torch.set_grad_enabled(torch.is_grad_enabled() and not frozen_encoder):
            if self.early:
                _, z = self.wm.encoder(frames)
                if self.lf is not None:
                    with torch.no_grad():
                        top, _ = self.wm.encoder(frames.flatten(0, 1))
                latents = [z]
            else:
                top, z = self.wm.encoder(frames.flatten(0, 1))
                z = z.view(B, 3, -1)
                latents = [z[:, 0], z[:, 1], z[:, 2]]
        logits = run_mlp(self.wm.id, torch.cat(latents + [a_prev], 1)).view(B, self.A, 3)
        target = (a_cur > -0.1).long() + (a_cur > 0.1).long()
        l_id = -logits.log_softmax(-1).gather(2, target.unsqueeze(-1)).squeeze(-1).mean()
        l_lf = None
        if self.lf is not None:
            t = top.detach().view(B, 3, -1)
            pred = run_mlp(self.lf, torch.cat([t[:, 0], t[:, 1], a_prev, a_cur], 1))
            l_lf = (pred - t[:, 2]).square().mean()
        _, zs = self.sm.encoder(frames[:, :2].flatten(0, 1))
        zs = zs.view(B, 2, -1)
        f = F.relu(self.sm.shared(torch.cat([zs[:, 0], zs[:, 1]], 1)))
        h = F.relu(self.sm.act0(torch.cat([f, actions[:, 1]], 1)))
        sm_logits = self.sm.heads(F.relu(self.sm.act1(h))).view(B, self.T, self.C)
        bin_ = torch.zeros_like(recorded, dtype=torch.long)
        for c in bins:
            bin_ += (recorded > c).long()
        l_sm = -sm_logits.log_softmax(-1).gather(2, bin_.unsqueeze(-1)).squeeze(-1).mean()
        return l_id, l_lf, l_sm
