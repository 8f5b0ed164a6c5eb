"""Playroom: the 3-D curiosity playroom of Haber et al., *Learning to Play With
Intrinsically-Motivated, Self-Aware Agents* (NeurIPS 2018), as Gymnasium environments.

    import gymnasium as gym
    import playroom  # registers Playroom-v0
    env = gym.make("Playroom-v0")                        # configs/cpu.toml: 64x64 frames, one object
    envs = gym.make_vec("Playroom-v0", num_envs=8)       # stepped on Rust threads outside the GIL

`playroom.env` documents the observation, action, reward, `info` and the checks on actions.
"""

import gymnasium

from .env import PlayroomEnv, PlayroomVectorEnv, SHAPE_NAMES

__all__ = ["PlayroomEnv", "PlayroomVectorEnv", "SHAPE_NAMES"]

if "Playroom-v0" not in gymnasium.registry:
    gymnasium.register(
        id="Playroom-v0",
        entry_point="playroom.env:PlayroomEnv",
        vector_entry_point="playroom.env:PlayroomVectorEnv",
    )
