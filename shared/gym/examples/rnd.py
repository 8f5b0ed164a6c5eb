#!/usr/bin/env python3
"""Random Network Distillation (Burda et al., ICLR 2019) in the playroom, written against
Gymnasium's vector API alone: an advantage actor-critic whose only reward is the error of a
predictor trained to match a fixed, random network on the frames it sees. It prints the share of
its steps in a play state (an object in view and within reach) as it trains; a random policy's
share on the same profile is what `random_agent.py` prints.

    .venv/bin/python shared/gym/examples/rnd.py --steps 20000 --envs 4
"""

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn

import playroom  # noqa: F401  (registers Playroom-v0)


def encoder(out):
    """Frames (N, 3, H, W) in [0, 1] -> features (N, out)."""
    return nn.Sequential(
        nn.Conv2d(3, 16, 5, stride=2, padding=2), nn.ReLU(),   # (N, 16, H/2, W/2)
        nn.Conv2d(16, 32, 5, stride=2, padding=2), nn.ReLU(),  # (N, 32, H/4, W/4)
        nn.Conv2d(32, 32, 3, stride=2, padding=1), nn.ReLU(),  # (N, 32, H/8, W/8)
        nn.Flatten(), nn.LazyLinear(out))


class ActorCritic(nn.Module):
    def __init__(self, action_dim):
        super().__init__()
        self.body = nn.Sequential(encoder(256), nn.ReLU())
        self.mean = nn.Linear(256, action_dim)
        self.value = nn.Linear(256, 1)
        self.log_std = nn.Parameter(torch.zeros(action_dim))

    def forward(self, x):
        h = self.body(x)
        dist = torch.distributions.Normal(torch.tanh(self.mean(h)), self.log_std.exp())
        return dist, self.value(h).squeeze(-1)


def frames(obs):
    """(N, H, W, 3) uint8 -> (N, 3, H, W) float in [0, 1]."""
    return torch.from_numpy(obs).permute(0, 3, 1, 2).float() / 255.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000, help="env steps over all envs")
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--rollout", type=int, default=16, help="steps per env between updates")
    ap.add_argument("--config", default="configs/cpu.toml")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.manual_seed(args.seed)

    envs = gym.make_vec("Playroom-v0", num_envs=args.envs, config=args.config)
    obs, _ = envs.reset(seed=args.seed)
    policy = ActorCritic(envs.single_action_space.shape[0])
    target, predictor = encoder(64), encoder(64)      # RND: the target stays as initialised
    with torch.no_grad():
        for net in (policy, target, predictor):
            net(frames(obs))                              # sizes the lazy layers
    target.requires_grad_(False)
    opt = torch.optim.Adam([*policy.parameters(), *predictor.parameters()], lr=3e-4)
    gamma, reward_scale = 0.99, None
    play, window, t0 = [], 0, time.perf_counter()

    for update in range(args.steps // (args.rollout * args.envs)):
        xs, acts, rewards = [], [], []
        for _ in range(args.rollout):
            x = frames(obs)
            with torch.no_grad():
                dist, _ = policy(x)
                a = dist.sample()                         # clipped to [-1, 1] by the env
            obs, _, _, _, info = envs.step(a.numpy())
            with torch.no_grad():                          # intrinsic reward: the predictor's error
                x_next = frames(obs)
                rewards.append(((predictor(x_next) - target(x_next)) ** 2).mean(-1))
            xs.append(x)
            acts.append(a)
            play.extend(info["play"].tolist())
        # Rewards in units of their running scale; returns bootstrapped, ignoring scene ends, as
        # RND treats its intrinsic stream (a scene's end is not the end of what can be learned).
        r = torch.stack(rewards)                                          # (rollout, envs)
        std = r.std().item()
        reward_scale = std if reward_scale is None else 0.99 * reward_scale + 0.01 * std
        with torch.no_grad():
            ret = policy(frames(obs))[1]
        returns = []
        for t in reversed(range(args.rollout)):
            ret = r[t] / (reward_scale + 1e-8) + gamma * ret
            returns.append(ret)
        returns = torch.stack(returns[::-1]).flatten()
        x, a = torch.cat(xs), torch.cat(acts)
        dist, value = policy(x)
        adv = (returns - value).detach()
        policy_loss = -(dist.log_prob(a).sum(-1) * adv).mean() - 1e-3 * dist.entropy().sum(-1).mean()
        value_loss = 0.5 * ((returns - value) ** 2).mean()
        rnd_loss = ((predictor(x) - target(x)) ** 2).mean()
        opt.zero_grad()
        (policy_loss + value_loss + rnd_loss).backward()
        opt.step()
        if len(play) - window >= 2000 or update == args.steps // (args.rollout * args.envs) - 1:
            recent = np.mean(play[window:])
            print(f"steps {len(play):6d} | play {recent:6.1%} | rnd loss {rnd_loss.item():.4f} | "
                  f"{len(play) / (time.perf_counter() - t0):.0f} steps/s")
            window = len(play)
    print(f"RND: {np.mean(play):.1%} of {len(play)} steps in a play state")
    envs.close()


if __name__ == "__main__":
    main()
