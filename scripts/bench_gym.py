#!/usr/bin/env python3
"""Steps per second of the Python environments (`playroom`), against the playroom alone in the same
run: one PlayroomEnv, and PlayroomVectorEnv at 1, 2, 4 and 8 rooms, each stepping uniform random
actions for `--seconds` (a scene's end resets as a user's loop would). The baseline is the Rust
playroom stepped from Python with nothing around it (`playroom._room.Room`: physics, render,
readback), so `env_over_room` is what the Gymnasium layer costs and `vector_N_over_env` what N rooms
on threads buy over one. Writes --json (a flat object) and prints a table.

Usage: scripts/bench_gym.py [--config configs/cpu.toml] [--seconds 5] [--json bench/raw/gym.json]
"""

import argparse
import json
import time

import numpy as np

import playroom
from playroom import _room
from playroom.env import config_path


def rate(step, seconds):
    """Steps per second of `step()` (which returns how many env steps it took) over `seconds`."""
    for _ in range(20):
        step()  # warm-up: the renderer's first frames
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        n += step()
    return n / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="configs/cpu.toml")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--json")
    ap.add_argument("--rust-json", help="`actor bench --json` of the same run: its env_steps_per_s_cpu is the Rust baseline")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    out = {}

    room = _room.Room(config_path(args.config), [], 0)
    dim = room.action_dim
    actions = rng.uniform(-1, 1, (4096, dim)).astype(np.float32).tolist()
    k = [0]

    def room_step():
        k[0] += 1
        _, over = room.step(actions[k[0] % 4096])
        room.frame()
        if over:
            room.reset(None)
        return 1

    out["room_steps_per_s"] = rate(room_step, args.seconds)
    room.close()

    env = playroom.PlayroomEnv(args.config)
    env.reset(seed=0)
    batch = rng.uniform(-1, 1, (4096, dim)).astype(np.float32)

    def env_step():
        k[0] += 1
        *_, truncated, _ = env.step(batch[k[0] % 4096])
        if truncated:
            env.reset()
        return 1

    out["env_steps_per_s"] = rate(env_step, args.seconds)
    env.close()
    out["env_over_room"] = out["env_steps_per_s"] / out["room_steps_per_s"]
    if args.rust_json:
        with open(args.rust_json) as f:
            out["rust_env_steps_per_s"] = json.load(f)["env_steps_per_s_cpu"]
        out["env_over_rust"] = out["env_steps_per_s"] / out["rust_env_steps_per_s"]

    for n in (1, 2, 4, 8):
        envs = playroom.PlayroomVectorEnv(n, config=args.config)
        envs.reset(seed=0)
        block = rng.uniform(-1, 1, (64, n, dim)).astype(np.float32)

        def vec_step():
            k[0] += 1
            envs.step(block[k[0] % 64])
            return n

        out[f"vector_{n}_steps_per_s"] = rate(vec_step, args.seconds)
        out[f"vector_{n}_over_env"] = out[f"vector_{n}_steps_per_s"] / out["env_steps_per_s"]
        envs.close()

    print(f"{'what':<24} {'steps/s':>10} {'ratio':>8}")
    print(f"{'playroom alone':<24} {out['room_steps_per_s']:>10.0f} {'1.00':>8}")
    print(f"{'PlayroomEnv':<24} {out['env_steps_per_s']:>10.0f} {out['env_over_room']:>8.2f}  (of the playroom alone)")
    if "rust_env_steps_per_s" in out:
        print(f"{'actor bench (Rust)':<24} {out['rust_env_steps_per_s']:>10.0f} {out['env_over_rust']:>8.2f}  (PlayroomEnv over it)")
    for n in (1, 2, 4, 8):
        print(f"{f'PlayroomVectorEnv, {n}':<24} {out[f'vector_{n}_steps_per_s']:>10.0f} {out[f'vector_{n}_over_env']:>8.2f}  (of one PlayroomEnv)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
