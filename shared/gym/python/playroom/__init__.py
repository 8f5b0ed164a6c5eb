"""Playroom: the 3-D curiosity playroom of Haber et al., *Learning to Play With
Intrinsically-Motivated, Self-Aware Agents* (NeurIPS 2018), as Gymnasium environments.

    import gymnasium as gym
    import playroom  # registers Playroom-v0
    env = gym.make("Playroom-v0")                        # configs/cpu.toml: 64x64 frames, one object
    envs = gym.make_vec("Playroom-v0", num_envs=8)       # stepped by worker processes, outside the GIL

`playroom.env` documents the observation, action, reward, `info` and the checks on actions.
"""

import os

# Set before the first room starts Mesa's lavapipe, as scripts/env.sh does for our processes:
# rasterising 64x64 frames on the calling thread is the fastest (0.16 against 0.27 ms a frame with
# lavapipe's own threads); a LP_NUM_THREADS the user set wins. Mesa's window-system layer warns on
# every start without a runtime directory, so one that is unset or missing gets a private one
# (owner-only, as env.sh makes it).
os.environ.setdefault("LP_NUM_THREADS", "0")
if not os.path.isdir(os.environ.get("XDG_RUNTIME_DIR", "")):
    _xdg = f"/tmp/playroom-xdg-{os.getuid()}"
    os.makedirs(_xdg, mode=0o700, exist_ok=True)
    if os.stat(_xdg).st_uid == os.getuid():
        os.chmod(_xdg, 0o700)
        os.environ["XDG_RUNTIME_DIR"] = _xdg

import gymnasium  # noqa: E402

from .env import PlayroomEnv, PlayroomVectorEnv, SHAPE_NAMES  # noqa: E402

__all__ = ["PlayroomEnv", "PlayroomVectorEnv", "SHAPE_NAMES"]

if "Playroom-v0" not in gymnasium.registry:
    gymnasium.register(
        id="Playroom-v0",
        entry_point="playroom.env:PlayroomEnv",
        vector_entry_point="playroom.env:PlayroomVectorEnv",
    )
