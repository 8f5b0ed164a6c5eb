"""The Playroom networks in PyTorch, mirroring shared/src/model/ layer for layer and name for name,
so weights exported by the Rust code (safetensors) load with `load_state_dict` as they are.
Used by check_weights.py (parity) and bench_pytorch.py (speed)."""

import torch
from torch import nn
import torch.nn.functional as F


class Encoder(nn.Module):
    """12 conv 3x3 (padding 1) + ReLU, 2x2/2 max-pool (ceil mode) after every other layer, one FC."""

    def __init__(self, channels, latent_dim, height, width):
        super().__init__()
        layers, cin, h, w = {}, 3, height, width
        for i, cout in enumerate(channels):
            layers[f"conv{i}"] = nn.Conv2d(cin, cout, 3, padding=1)
            if i % 2 == 1:
                h, w = (h + 1) // 2, (w + 1) // 2
            cin = cout
        for name, layer in layers.items():
            self.add_module(name, layer)
        self.n = len(channels)
        self.top_dim = cin * h * w
        self.fc = nn.Linear(self.top_dim, latent_dim)

    def forward(self, frames_u8):
        """u8 [N,H,W,3] -> (top conv flattened [N,D], latent [N,L])."""
        x = frames_u8.permute(0, 3, 1, 2).float().contiguous() / 255.0
        for i in range(self.n):
            x = F.relu(getattr(self, f"conv{i}")(x))
            if i % 2 == 1:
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
        self.wm = nn.Module()
        self.wm.encoder = Encoder(arch["encoder_channels"], L, H, W)
        self.wm.id = mlp(3 * L + A, arch["id_hidden"], 3 * A)
        D = self.wm.encoder.top_dim
        self.lf = mlp(2 * D + 2 * A, arch["lf_hidden"], D) if latent_future else None
        S = arch["sm_hidden"]
        self.sm = nn.Module()
        self.sm.encoder = Encoder(arch["encoder_channels"], L, H, W)
        self.sm.shared = nn.Linear(2 * L, S)
        self.sm.act0 = nn.Linear(S + A, S)
        self.sm.act1 = nn.Linear(S, S)
        self.sm.heads = nn.Linear(S, self.T * self.C)

    def losses(self, frames, actions, masked, recorded, bins, frozen_encoder=False):
        """The learner's three losses (batch means), as shared/src/model/trainer.rs computes them."""
        B = frames.shape[0]
        flat = frames.flatten(0, 1)
        if frozen_encoder:
            with torch.no_grad():
                top, z = self.wm.encoder(flat)
        else:
            top, z = self.wm.encoder(flat)
        z = z.view(B, 3, -1)
        a_prev, a_cur = masked[:, 0], masked[:, 1]
        logits = run_mlp(self.wm.id, torch.cat([z[:, 0], z[:, 1], z[:, 2], a_prev], 1)).view(B, self.A, 3)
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
