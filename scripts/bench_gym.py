#!/usr/bin/env python3
"""Steps per second of the Python environments (`playroom`), against the playroom alone in the same
run: one PlayroomEnv, and PlayroomVectorEnv at 1, 2, 4 and 8 rooms. The baseline is the Rust
playroom in a native loop over the same actions (`Room.native_steps_per_s`: physics, render,
readback, no Python between steps), drawn with lavapipe as a room in the user's process is, and
with GL, the profile's renderer, as the actors and the vector env's workers draw; beside them the
same room stepped from Python with nothing around it (`playroom._room.Room`), and with
--rust-json `actor bench`'s own rate on its own scenes (`env_steps_per_s_cpu`).

Every contender replays the same seeded room and the same uniform random actions, so all draw the
same frames; they take turns, `--rounds` rounds of `--steps` steps each, so the host's drift from
one minute to the next falls on all of them alike. A figure is the median over rounds; a ratio is
the median of the rounds' ratios. `env_over_native_gl` is what the worker process, Python and the
Gymnasium layer cost (`env_threads_over_native` the same for a room in this process);
`vector_N_over_env` what N rooms buy over one env (worker processes, the default; at 2 rooms also
with worker threads); `native_2_over_env` what two rooms, each in a native loop on a thread of its
own with no step in common, give over one env: the most a 2-room vector env on threads could reach
on this host. Writes --json (a flat object) and prints a table.

Usage: scripts/bench_gym.py [--config configs/cpu.toml] [--rounds 9] [--steps 2000]
                            [--json bench/raw/gym.json] [--rust-json bench/raw/gym_rust.json]
"""

import argparse
import json
import statistics
import threading
import time

import numpy as np

import playroom
from playroom import _room
from playroom.env import config_path

VECTOR_SIZES = (1, 2, 4, 8)


def contenders(config, dim):
    """name -> open(), which returns (step(action) -> env steps taken, close); for "native", the
    room itself in place of step."""
    def native():
        r = _room.Room(config, [], 0)  # in this process: lavapipe, as PlayroomEnv's
        r.reset(0)
        return r, r.close

    def native_gl():
        r = _room.Room(config, ['playroom.render_backend="gl"'], 0)  # the profile's, as the actors'
        r.reset(0)
        return r, r.close

    def native_2():
        # Two rooms drawn as the vector env draws them (lavapipe), each in its own native loop on
        # a thread of its own, with no step in common: what two rooms can give on this host.
        rooms = [_room.Room(config, ['playroom.render_backend="vulkan"'], 0) for _ in range(2)]
        for r in rooms:
            r.reset(0)
        return rooms, lambda: [r.close() for r in rooms]

    def room():
        r = _room.Room(config, [], 0)
        r.reset(0)

        def step(a):
            _, over = r.step(a.tolist())
            r.frame()
            if over:
                r.reset(None)
            return 1
        return step, r.close

    def env(workers="processes"):
        def make():
            e = playroom.PlayroomEnv(config, workers=workers)
            e.reset(seed=0)

            def step(a):
                *_, truncated, _ = e.step(a)
                if truncated:
                    e.reset()
                return 1
            return step, e.close
        return make

    def vector(n, workers="processes"):
        def make():
            v = playroom.PlayroomVectorEnv(n, config=config, workers=workers)
            v.reset(seed=[0] * n)  # every room the same scene, as the single env's

            def step(a):
                v.step(np.broadcast_to(a, (n, dim)))  # autoreset: a scene's end resets its room
                return n
            return step, v.close
        return make

    out = {"native": native, "native_gl": native_gl, "native_2": native_2, "room": room, "env": env(), "env_threads": env("threads")}
    out.update({f"vector_{n}": vector(n) for n in VECTOR_SIZES})
    out["vector_2_threads"] = vector(2, "threads")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="configs/cpu.toml")
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--steps", type=int, default=2000, help="steps of each contender per round")
    ap.add_argument("--json")
    ap.add_argument("--rust-json", help="`actor bench --json` of the same run: its env_steps_per_s_cpu is the Rust baseline")
    args = ap.parse_args()
    config = config_path(args.config)
    dim = _room.Room(config, [], 0).action_dim
    actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, dim)).astype(np.float32)

    rates = {name: [] for name in contenders(config, dim)}
    for r in range(args.rounds):
        order = list(contenders(config, dim).items())
        order = order[r % len(order):] + order[: r % len(order)]  # each round starts elsewhere
        for name, make in order:
            step, close = make()
            if name in ("native", "native_gl"):
                # `step` is the room itself: a native loop over the same actions.
                step.native_steps_per_s(np.ascontiguousarray(actions[:20], "<f4").tobytes())  # warm-up
                rates[name].append(step.native_steps_per_s(np.ascontiguousarray(actions, "<f4").tobytes()))
                close()
                continue
            if name == "native_2":
                got = [0.0, 0.0]
                data = np.ascontiguousarray(actions, "<f4").tobytes()

                def loop(k):
                    step[k].native_steps_per_s(data[: 20 * dim * 4])  # warm-up
                    got[k] = step[k].native_steps_per_s(data)
                threads = [threading.Thread(target=loop, args=(k,)) for k in range(2)]
                for t in threads:
                    t.start()
                for t in threads:
                    t.join()
                rates[name].append(sum(got))
                close()
                continue
            for a in actions[:20]:
                step(a)  # warm-up: the renderer's first frames
            n, t0 = 0, time.perf_counter()
            for a in actions:
                n += step(a)
            rates[name].append(n / (time.perf_counter() - t0))
            close()

    def ratio(a, b):
        return statistics.median(x / y for x, y in zip(rates[a], rates[b]))

    out = {f"{name}_steps_per_s": statistics.median(r) for name, r in rates.items()}
    out["env_over_room"] = ratio("env_threads", "room")
    out["env_over_native_gl"] = ratio("env", "native_gl")
    out["env_threads_over_native"] = ratio("env_threads", "native")
    out["room_over_native"] = ratio("room", "native")
    for n in VECTOR_SIZES:
        out[f"vector_{n}_over_env"] = ratio(f"vector_{n}", "env")
    out["vector_2_threads_over_env"] = ratio("vector_2_threads", "env")
    out["vector_2_over_native_gl"] = ratio("vector_2", "native_gl")
    out["native_2_over_env"] = ratio("native_2", "env")
    out["vector_2_over_native_2"] = ratio("vector_2", "native_2")
    if args.rust_json:
        with open(args.rust_json) as f:
            out["rust_env_steps_per_s"] = json.load(f)["env_steps_per_s_cpu"]
        out["env_over_rust"] = out["env_steps_per_s"] / out["rust_env_steps_per_s"]

    print(f"{args.rounds} rounds of {args.steps} steps each, the contenders taking turns; medians")
    print(f"{'what':<24} {'steps/s':>10} {'ratio':>8}")
    print(f"{'playroom, native loop':<24} {out['native_steps_per_s']:>10.0f} {'1.00':>8}  (lavapipe, as a room in this process)")
    print(f"{'  the same, GL':<24} {out['native_gl_steps_per_s']:>10.0f} {out['native_gl_steps_per_s'] / out['native_steps_per_s']:>8.2f}  (the profile's renderer, as the actors')")
    print(f"{'playroom from Python':<24} {out['room_steps_per_s']:>10.0f} {out['room_over_native']:>8.2f}  (of the native loop)")
    print(f"{'PlayroomEnv':<24} {out['env_steps_per_s']:>10.0f} {out['env_over_native_gl']:>8.2f}  (of the GL native loop: a worker process, the default)")
    print(f"{'PlayroomEnv, threads':<24} {out['env_threads_steps_per_s']:>10.0f} {out['env_threads_over_native']:>8.2f}  (of the native loop: in this process)")
    if "rust_env_steps_per_s" in out:
        print(f"{'actor bench (Rust)':<24} {out['rust_env_steps_per_s']:>10.0f} {out['env_over_rust']:>8.2f}  (PlayroomEnv over it)")
    for n in VECTOR_SIZES:
        print(f"{f'PlayroomVectorEnv, {n}':<24} {out[f'vector_{n}_steps_per_s']:>10.0f} {out[f'vector_{n}_over_env']:>8.2f}  (of one PlayroomEnv)")
    print(f"{'  at 2, over one GL room':<24} {'':>10} {out['vector_2_over_native_gl']:>8.2f}  (of the GL native loop)")
    print(f"{'PlayroomVectorEnv, 2, threads':<24} {out['vector_2_threads_steps_per_s']:>10.0f} {out['vector_2_threads_over_env']:>8.2f}  (of one PlayroomEnv)")
    print(f"{'2 rooms, 2 native loops':<24} {out['native_2_steps_per_s']:>10.0f} {out['native_2_over_env']:>8.2f}  (of one PlayroomEnv:"
          f" the host's ceiling for 2 rooms; the vector env gets {out['vector_2_over_native_2']:.2f} of it)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
