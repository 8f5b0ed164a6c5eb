"""A trained Playroom agent in PyTorch: the networks of `playroom.networks` with a run's weights,
acting as our actors do — the curious policy scores K uniform candidate actions by the
self-model's σ (its expected loss bins summed over the horizon) and draws one from π ∝ exp(β σ);
a random-policy variant (…-RP) draws uniformly.

    agent = playroom.agent.load("results/cpu/ladder/R1-ID-SP-s0")   # config.toml + weights.safetensors
    env = playroom.PlayroomEnv(agent.config_path, overrides=...)
    obs, _ = env.reset(seed=0)
    action = agent.act(obs)          # keeps o_{t-1}; call agent.reset() at a scene's start

Weights come from `learner export --run-dir RUN` (RUN/weights.safetensors).
"""

import json
import tomllib
from pathlib import Path

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import load_file

from .networks import Models, run_mlp  # noqa: F401  (run_mlp: for users extending the agent)


class Agent:
    """The policy of one trained run (module docs)."""

    def __init__(self, models, config, config_path):
        self.models = models.eval()
        self.config = config
        self.config_path = str(config_path)
        policy = config.get("policy", {})
        self.candidates = int(policy.get("candidates", 1000))
        self.beta = float(policy.get("beta", 1.0))
        self.variant = config.get("model", {}).get("variant", "ID-SP")
        self.curious = self.variant.endswith("-SP")
        self.action_dim = models.A
        self._prev = None

    def reset(self):
        """A new scene: the next action has no previous frame (drawn uniformly, as the actor does)."""
        self._prev = None

    @torch.no_grad()
    def scores(self, prev_frame, frame, candidates):
        """σ of `candidates` [K, A] in the state (o_{t-1}, o_t), uint8 H x W x 3 frames → [K]."""
        frames = torch.from_numpy(np.stack([prev_frame, frame]).astype(np.uint8))  # [2,H,W,3]
        _, z = self.models.sm.encoder(frames)  # [2,L]
        f = torch.relu(self.models.sm.shared(torch.cat([z[0:1], z[1:2]], 1)))  # [1,S]
        c = torch.as_tensor(np.asarray(candidates, np.float32))  # [K,A]
        h = torch.relu(self.models.sm.act0(torch.cat([f.expand(c.shape[0], -1), c], 1)))
        logits = self.models.sm.heads(torch.relu(self.models.sm.act1(h))).view(c.shape[0], self.models.T, self.models.C)
        bins = torch.arange(self.models.C, dtype=torch.float32)
        return (logits.softmax(-1) * bins).sum((1, 2))  # [K]

    @torch.no_grad()
    def act(self, frame, generator=None):
        """a_t for the frame o_t (uint8 H x W x 3), given the frame of the previous call."""
        prev, self._prev = self._prev, frame
        if not self.curious or prev is None:
            return (torch.rand(self.action_dim, generator=generator) * 2 - 1).numpy()
        candidates = torch.rand(self.candidates, self.action_dim, generator=generator) * 2 - 1  # [K,A]
        sigma = self.scores(prev, frame, candidates.numpy())
        if not torch.isfinite(sigma).all():
            return candidates[0].numpy()  # as the actor: a self-model gone non-finite ranks nothing
        k = torch.multinomial(torch.softmax(self.beta * sigma, 0), 1, generator=generator).item()
        return candidates[k].numpy()


def load(run_dir, weights=None):
    """The agent of a run directory: its config.toml and `weights` (default RUN/weights.safetensors)."""
    run_dir = Path(run_dir)
    path = Path(weights) if weights else run_dir / "weights.safetensors"
    if not path.exists():
        raise FileNotFoundError(f"{path}: export the run's weights first (learner export --run-dir {run_dir})")
    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata()
    arch = json.loads(meta["architecture"])
    variant = meta.get("variant", "ID-SP")
    models = Models(arch, latent_future=variant.startswith("LF"))
    models.load_state_dict(load_file(str(path)), strict=True)
    config_path = run_dir / "config.toml"
    config = tomllib.loads(config_path.read_text())
    return Agent(models, config, config_path)
