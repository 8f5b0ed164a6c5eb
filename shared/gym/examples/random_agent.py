#!/usr/bin/env python3
"""A random agent in the playroom: the share of its steps in a play state (an object in view and
within reach). On the cpu profile, whose pushes reach 4 N, a random policy plays about 8% of its
steps (one scene's share varies widely); at the paper's 30 N it plays 0.3-0.4%, the paper's ID-RP
figure."""

import gymnasium as gym

import playroom  # noqa: F401  (registers Playroom-v0)

env = gym.make("Playroom-v0")                      # configs/cpu.toml: 64x64 frames, one object
obs, info = env.reset(seed=0)
play = 0
for step in range(20000):
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    play += info["play"]
    if terminated or truncated:                    # a scene's end: the next scene
        obs, info = env.reset()
print(f"random agent: {play / 20000:.1%} of 20000 steps in a play state")
env.close()
