"""The playroom as Gymnasium environments: the same rapier3d room, wgpu frames and ground truth
our actors step (`shared/room`), through the native module `playroom._room`.

- Observation: the RGB frame, uint8, (height, width, 3) of the profile (64 x 64 on `cpu`).
- Action: Box(-1, 1, (2 + 6 N,)) with the actors' layout: forward speed, yaw rate, then per
  object slot a force and a torque (x, y, z), slots ordered left to right by pixel centroid.
  Values outside [-1, 1] are clipped as the playroom clips an actor's; a non-finite value or a
  wrong shape is refused with ValueError and nothing is stepped.
- Reward: 0 (the paper's agents have none), or with `reward="play"` 1 in a play state.
- `truncated` at a scene's end (its length, or an object that left the room); never `terminated`.
- `info`: the ground truth of the frame (objects in view and actionable, distances, centroids,
  positions, the play state) and the action as it acted (`masked_action`). Distances, centroids
  and positions are the room's float32 values widened to Python floats (0.1 reads
  0.10000000149011612), as numpy's float32 would give them.
- Where the rooms run: in worker processes by default (`workers="processes"`, drawing with the
  profile's renderer), or in this process (`workers="threads"`, drawing with lavapipe); the frames
  are the same bytes either way. A worker that dies is a RuntimeError; `close()` stops them.
"""

import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _room

SHAPE_NAMES = list(_room.SHAPE_NAMES)
REWARDS = (None, "none", "play")
# The repository the package was built from: its profiles are found from anywhere.
_REPO = Path(__file__).resolve().parents[4]


def config_path(config):
    """`config` as given, or if it does not exist there, relative to the repository root."""
    p = Path(config)
    if p.exists() or p.is_absolute():
        return str(p)
    q = _REPO / p
    return str(q if q.exists() else p)


def _toml_value(v):
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, float, np.integer, np.floating)):
        return repr(v.item() if hasattr(v, "item") else v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"override value {v!r}: use a bool, number, string or list")


def overrides_list(overrides):
    """`{"playroom.f_max": 4.0}` or `["playroom.f_max=4.0"]` as the `--set` strings of our CLI."""
    if overrides is None:
        return []
    if isinstance(overrides, dict):
        return [f"{k}={_toml_value(v)}" for k, v in overrides.items()]
    return [str(o) for o in overrides]


def _check_reward(reward):
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    return reward == "play"


WORKERS = ("processes", "threads")


class PlayroomEnv(gym.Env):
    """One playroom (module docs). `workers="processes"` (the default) steps it in a worker process
    of its own, started with this interpreter, drawing with the profile's renderer (GL on cpu);
    `"threads"` in this process, drawing with lavapipe unless `overrides` names
    `playroom.render_backend`: Mesa's GL driver in the user's process would crash torch's triton
    when it loads later (`playroom._room`'s `in_process` says why). The frames are the same bytes;
    the worker process steps more rooms a second (bench/report.md)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config="configs/cpu.toml", overrides=None, render_mode="rgb_array", reward=None, workers="processes"):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        if workers not in WORKERS:
            raise ValueError(f"workers must be one of {WORKERS}, got {workers!r}")
        self._play_reward = _check_reward(reward)
        self._room = _room.Rooms(config_path(config), [0], overrides_list(overrides), processes=workers == "processes")
        self.render_mode = render_mode
        h, w = self._room.image_shape
        self._shape = (h, w, 3)
        self._dim = self._room.action_dim
        self.observation_space = spaces.Box(0, 255, self._shape, np.uint8)
        self.action_space = spaces.Box(-1.0, 1.0, (self._dim,), np.float32)
        self._seeded = False

    def _obs(self, frames=None):
        frames = self._room.frames() if frames is None else frames
        return np.frombuffer(frames, np.uint8).reshape(self._shape).copy()

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, np.integer):
            seed = int(seed)
        super().reset(seed=seed)
        if seed is not None:
            self._room.reset(0, int(seed) % 2**64)
        elif not self._seeded:
            # No seed ever: the scenes follow the env's own random generator (seeded by Gymnasium).
            self._room.reset(0, int(self.np_random.integers(2**63)))
        else:
            self._room.reset(0, None)
        self._seeded = True
        info = self._room.info(0)
        info["masked_action"] = np.zeros(self._dim, np.float32)
        return self._obs(), info

    def step(self, action):
        a = np.asarray(action, dtype=np.float32)
        if a.shape != (self._dim,):
            raise ValueError(f"action shape {a.shape}, expected ({self._dim},)")
        masked, ended, frames, *_ = self._room.step(np.ascontiguousarray(a, "<f4").tobytes(), [True])
        info = self._room.info(0)  # the ground truth, as the module docs list it
        info["masked_action"] = np.frombuffer(masked, "<f4").copy()
        reward = float(info["play"]) if self._play_reward else 0.0
        return self._obs(frames), reward, False, bool(ended[0]), info

    def render(self):
        return self._obs() if self.render_mode == "rgb_array" else None

    def close(self):
        self._room.close()


class PlayroomVectorEnv(VectorEnv):
    """`num_envs` playrooms stepped together, outside the GIL. Autoreset: next step (Gymnasium's
    default): the step after a scene's end resets that room, returns its first frame with reward
    0 and ignores its action.

    The rooms are split into one share per core, each stepped by a worker: `workers="processes"`
    (the default), a process of its own started with this interpreter, exchanging actions and
    frames through shared memory and drawing with the profile's renderer (GL on cpu), so this
    process loads no renderer; `"threads"`, the calling thread and a thread per other core of this
    process, drawing with lavapipe as `PlayroomEnv` does. Processes step more rooms a second on a
    CPU (bench/report.md); threads start faster and need no /dev/shm. The frames are the same bytes
    either way. `spin_us`: how long a waiting side spins before it sleeps (the module's default,
    about one step, unless given; 0 sleeps at once, which suits a machine busy with other work)."""

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs, config="configs/cpu.toml", overrides=None, render_mode="rgb_array", reward=None, spin_us=None,
                 workers="processes"):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        if workers not in WORKERS:
            raise ValueError(f"workers must be one of {WORKERS}, got {workers!r}")
        self._play_reward = _check_reward(reward)
        self.num_envs = num_envs
        self.render_mode = render_mode
        spin = {} if spin_us is None else {"spin_us": int(spin_us)}
        self._rooms = _room.Rooms(config_path(config), list(range(num_envs)), overrides_list(overrides), processes=workers == "processes", **spin)
        h, w = self._rooms.image_shape
        self._shape = (h, w, 3)
        self._dim = self._rooms.action_dim
        self.single_observation_space = spaces.Box(0, 255, self._shape, np.uint8)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self._dim,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._autoreset = np.zeros(num_envs, bool)

    def _obs(self, frames):
        return np.frombuffer(frames, np.uint8).reshape((self.num_envs, *self._shape)).copy()

    def _infos(self, masked, in_view, actionable, distance):
        n_actionable = np.frombuffer(actionable, "<u4").astype(np.int64)
        return {
            "play": n_actionable >= 1,
            "n_in_view": np.frombuffer(in_view, "<u4").astype(np.int64),
            "n_actionable": n_actionable,
            "mean_distance": np.frombuffer(distance, "<f4").copy(),
            "masked_action": masked,
        }

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, np.integer):
            seed = int(seed)
        # Gymnasium seeds its own generator from an int only; a list seeds the rooms alone.
        super().reset(seed=seed if isinstance(seed, int) else None)
        if seed is None:
            seeds = [int(s) for s in self.np_random.integers(2**63, size=self.num_envs)]
        elif isinstance(seed, int):
            seeds = [(seed + i) % 2**64 for i in range(self.num_envs)]
        else:
            seeds = [int(s) % 2**64 for s in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
        for i, s in enumerate(seeds):
            self._rooms.reset(i, s)
        self._autoreset[:] = False
        masked = np.zeros((self.num_envs, self._dim), np.float32)
        return self._obs(self._rooms.frames()), self._infos(masked, *self._rooms.summary())

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float32)
        if a.shape != (self.num_envs, self._dim):
            raise ValueError(f"actions shape {a.shape}, expected ({self.num_envs}, {self._dim})")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite")
        if self._autoreset.any():
            for i in np.flatnonzero(self._autoreset):
                self._rooms.reset(int(i), None)
        stepped = ~self._autoreset
        masked, ended, frames, *summary = self._rooms.step(np.ascontiguousarray(a, "<f4").tobytes(), stepped.tolist())
        masked = np.frombuffer(masked, "<f4").reshape(self.num_envs, self._dim).copy()
        infos = self._infos(masked, *summary)
        truncations = np.array(ended) & stepped
        rewards = (infos["play"] & stepped).astype(np.float64) if self._play_reward else np.zeros(self.num_envs)
        self._autoreset = truncations.copy()
        return self._obs(frames), rewards, np.zeros(self.num_envs, bool), truncations, infos

    def render(self):
        return self._obs(self._rooms.frames()) if self.render_mode == "rgb_array" else None

    def close_extras(self, **kwargs):
        self._rooms.close()
