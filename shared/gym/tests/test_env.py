"""The playroom's Gymnasium environments against what users rely on: Gymnasium's own checker,
determinism, the vector env's autoreset, equality with the Rust actor's playroom, bad input."""

import json
import os
import signal
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import playroom

ROOT = Path(__file__).resolve().parents[3]
SMOKE = str(ROOT / "configs" / "smoke.toml")
CPU = str(ROOT / "configs" / "cpu.toml")
# Short scenes, so a test sees several ends.
SHORT = {"playroom.scene_length_min": 8, "playroom.scene_length_max": 9}


def rollout(env, seed, steps, action_seed=0):
    """Frames, infos and masked actions of `steps` seeded random actions from reset(seed)."""
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    frames, truths = [obs], [info]
    for _ in range(steps):
        obs, _, _, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        frames.append(obs)
        truths.append(info)
        if truncated:
            break
    return np.stack(frames), truths


def test_gymnasiums_env_checker_passes():
    env = gym.make("Playroom-v0", config=SMOKE)
    check_env(env.unwrapped)
    env.close()


def test_make_and_make_vec_build_the_registered_envs():
    env = gym.make("Playroom-v0", config=SMOKE)
    obs, info = env.reset(seed=1)
    assert obs.shape == (32, 32, 3) and obs.dtype == np.uint8
    assert env.action_space.shape == (8,) and env.observation_space.contains(obs)
    assert {"play", "n_in_view", "n_actionable", "objects", "masked_action"} <= info.keys()
    env.close()
    envs = gym.make_vec("Playroom-v0", num_envs=3, config=SMOKE)
    obs, _ = envs.reset(seed=1)
    assert obs.shape == (3, 32, 32, 3)
    envs.close()


def test_the_same_seed_and_actions_give_the_same_frames_bit_for_bit():
    env = playroom.PlayroomEnv(SMOKE)
    a, ta = rollout(env, seed=7, steps=30)
    inline = playroom.PlayroomEnv(SMOKE, workers="threads")
    assert np.array_equal(rollout(inline, seed=7, steps=30)[0], a), "a room in this process draws the worker's frames"
    inline.close()
    rollout(env, seed=8, steps=10)
    b, tb = rollout(env, seed=7, steps=30)
    assert np.array_equal(a, b)
    assert [t["n_actionable"] for t in ta] == [t["n_actionable"] for t in tb]
    c, _ = rollout(env, seed=9, steps=30)
    assert not np.array_equal(a[: len(c)], c[: len(a)]), "another seed, another room"
    env.close()


def test_determinism_holds_across_processes():
    code = (
        "import hashlib, sys, numpy as np, playroom\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from test_env import rollout\n"
        f"env = playroom.PlayroomEnv({SMOKE!r})\n"
        "frames, _ = rollout(env, seed=11, steps=25)\n"
        "print(hashlib.sha256(frames.tobytes()).hexdigest())\n"
    )
    digests = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() for _ in range(2)}
    env = playroom.PlayroomEnv(SMOKE)
    import hashlib

    frames, _ = rollout(env, seed=11, steps=25)
    digests.add(hashlib.sha256(frames.tobytes()).hexdigest())
    assert len(digests) == 1, digests


def read_png(path):
    """An 8-bit RGB PNG (as `actor snapshot` writes them) as an H x W x 3 array."""
    data = Path(path).read_bytes()
    pos, chunks, width, height = 8, [], 0, 0
    while pos < len(data):
        (length,), kind = struct.unpack(">I", data[pos : pos + 4]), data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour = struct.unpack(">IIBB", body[:10])
            assert (depth, colour) == (8, 2), "8-bit RGB"
        elif kind == b"IDAT":
            chunks.append(body)
        pos += 12 + length
    raw, stride = zlib.decompress(b"".join(chunks)), width * 3
    out, prev = np.zeros((height, stride), np.uint8), np.zeros(stride, np.int32)
    for y in range(height):
        f, line = raw[y * (stride + 1)], np.frombuffer(raw, np.uint8, stride, y * (stride + 1) + 1).astype(np.int32)
        cur = np.zeros(stride, np.int32)
        for x in range(stride):
            a = cur[x - 3] if x >= 3 else 0
            b, c = prev[x], (prev[x - 3] if x >= 3 else 0)
            if f == 0:
                pred = 0
            elif f == 1:
                pred = a
            elif f == 2:
                pred = b
            elif f == 3:
                pred = (a + b) // 2
            else:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[x] = (line[x] + pred) & 0xFF
        out[y], prev = cur, cur
    return out.reshape(height, width, 3)


def test_frames_and_play_states_equal_the_rust_actors(tmp_path):
    actor = ROOT / "target" / "release" / "actor"
    out = tmp_path / "snapshot"
    subprocess.run([str(actor), "snapshot", "--config", SMOKE, "--seed", "5", "--steps", "40", "--out", str(out)], check=True, capture_output=True)
    entries = json.loads((out / "ground_truth.json").read_text())
    env = playroom.PlayroomEnv(SMOKE)
    obs, info = env.reset(seed=5)
    compared = 0
    for e in entries:
        if e["scene_id"] != 0:
            break  # the actor's playroom starts the next scene at once; the env waits for reset()
        assert np.array_equal(obs, read_png(out / f"frame_{e['step']:05}.png")), f"frame {e['step']}"
        truth = e["ground_truth"]
        assert (info["n_in_view"], info["n_actionable"], info["play"]) == (truth["n_in_view"], truth["n_actionable"], truth["n_actionable"] >= 1)
        assert info["mean_distance"] == pytest.approx(truth["mean_distance"], abs=1e-6)
        obs, _, _, truncated, info = env.step(np.array(e["action"], np.float32))
        assert np.array_equal(info["masked_action"], np.array(e["masked_action"], np.float32))
        compared += 1
        if truncated:
            break
    assert compared >= 30, f"only {compared} steps compared"
    env.close()


@pytest.mark.parametrize("workers", playroom.env.WORKERS)
def test_the_vector_env_resets_a_room_on_the_step_after_its_scene_ended(workers):
    envs = playroom.PlayroomVectorEnv(2, config=SMOKE, overrides=SHORT, workers=workers)
    obs, _ = envs.reset(seed=3)
    single = playroom.PlayroomEnv(SMOKE, overrides=SHORT)
    first, _ = single.reset(seed=3)
    assert np.array_equal(obs[0], first), "room i starts from seed + i"
    actions = np.zeros((2, envs.single_action_space.shape[0]), np.float32)
    truncated_at = None
    for t in range(1, 12):
        obs, rewards, terminated, truncated, infos = envs.step(actions)
        assert not terminated.any()
        if truncated.any():
            truncated_at = t
            break
    assert truncated_at == 8 and truncated.all(), "an 8-step scene ends at its 8th step"
    # The next step resets both rooms: their action is ignored, the frame is a new scene's first.
    obs, rewards, terminated, truncated, infos = envs.step(np.ones_like(actions))
    assert not truncated.any() and (rewards == 0).all()
    assert (infos["masked_action"] == 0).all(), "the action of a resetting room is not stepped"
    assert not np.array_equal(obs[0], first), "a new scene, not the seed's first again"
    yaw = np.zeros_like(actions)
    yaw[:, 1] = 0.5  # a turn is never blocked, so a stepped room's masked action keeps it
    obs, rewards, terminated, truncated, infos = envs.step(yaw)
    assert not truncated.any() and (infos["masked_action"][:, 1] == 0.5).all(), "both rooms stepped again"
    envs.close()
    single.close()


def test_play_reward_is_one_exactly_in_a_play_state():
    env = playroom.PlayroomEnv(SMOKE, reward="play")
    env.reset(seed=2)
    for _ in range(40):
        _, reward, _, truncated, info = env.step(env.action_space.sample())
        assert reward == float(info["play"])
        if truncated:
            env.reset()
    with pytest.raises(ValueError, match="reward must be one of"):
        playroom.PlayroomEnv(SMOKE, reward="curiosity")


def test_bad_input_raises_clearly_and_leaves_the_env_usable():
    env = playroom.PlayroomEnv(SMOKE)
    env.reset(seed=4)
    with pytest.raises(ValueError, match=r"action shape \(7,\), expected \(8,\)"):
        env.step(np.zeros(7, np.float32))
    bad = np.zeros(8, np.float32)
    bad[3] = np.nan
    with pytest.raises(ValueError, match=r"action\[3\] is NaN"):
        env.step(bad)
    bad[3] = np.inf
    with pytest.raises(ValueError, match="must be finite"):
        env.step(bad)
    # Out of range is clipped, as the playroom clips an actor's: the same step as the clipped action.
    a = np.full(8, 5.0, np.float32)
    env.reset(seed=4)
    big, *_ , info_big = env.step(a)
    env.reset(seed=4)
    clipped, *_ , info_clipped = env.step(np.clip(a, -1, 1))
    assert np.array_equal(big, clipped) and np.array_equal(info_big["masked_action"], info_clipped["masked_action"])
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(8, np.float32))
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=1)


def test_an_unknown_config_key_gets_the_message_of_the_cli():
    with pytest.raises(ValueError) as err:
        playroom.PlayroomEnv(SMOKE, overrides={"playroom.f_maxx": 4.0})
    cli = subprocess.run(
        [str(ROOT / "target" / "release" / "actor"), "snapshot", "--config", SMOKE, "--set", "playroom.f_maxx=4.0", "--out", "/nonexistent"],
        capture_output=True,
        text=True,
    )
    assert cli.returncode == 2
    assert str(err.value) in cli.stderr, f"python: {err.value}\ncli: {cli.stderr}"
    assert "f_maxx" in str(err.value)
    with pytest.raises(ValueError, match="playroom.f_max"):
        playroom.PlayroomEnv(SMOKE, overrides={"playroom.f_max": -1.0})


def test_a_scene_end_must_be_followed_by_reset():
    env = playroom.PlayroomEnv(SMOKE, overrides=SHORT)
    env.reset(seed=1)
    for _ in range(8):
        *_, truncated, _ = env.step(np.zeros(8, np.float32))
    assert truncated
    with pytest.raises(RuntimeError, match=r"call reset\(\)"):
        env.step(np.zeros(8, np.float32))
    env.reset()
    env.step(np.zeros(8, np.float32))
    env.close()


def test_the_vector_env_refuses_bad_actions_and_stays_usable():
    envs = playroom.PlayroomVectorEnv(2, config=SMOKE)
    envs.reset(seed=5)
    with pytest.raises(ValueError, match=r"actions shape \(8,\), expected \(2, 8\)"):
        envs.step(np.zeros(8, np.float32))
    bad = np.zeros((2, 8), np.float32)
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        envs.step(bad)
    obs, *_ = envs.step(np.zeros((2, 8), np.float32))
    assert obs.shape == (2, 32, 32, 3)
    # Room i of a vector env is the single env seeded with seed + i, step for step.
    single = playroom.PlayroomEnv(SMOKE)
    a, _ = rollout(single, seed=6, steps=10)
    envs.reset(seed=5)
    rng = np.random.default_rng(0)
    frames = [envs.reset(seed=5)[0][1]]
    for _ in range(10):
        step = np.stack([np.zeros(8, np.float32), rng.uniform(-1, 1, 8).astype(np.float32)])
        frames.append(envs.step(step)[0][1])
    assert np.array_equal(np.stack(frames), a)
    envs.close()
    with pytest.raises(RuntimeError, match="closed"):
        envs.step(np.zeros((2, 8), np.float32))


def test_the_vector_env_takes_one_seed_a_seed_per_room_or_a_numpy_integer():
    envs = playroom.PlayroomVectorEnv(2, config=SMOKE)
    single = playroom.PlayroomEnv(SMOKE)
    by_int, _ = envs.reset(seed=np.int64(12))
    by_list, _ = envs.reset(seed=[12, 13])
    assert np.array_equal(by_int, by_list)
    assert np.array_equal(by_list[1], single.reset(seed=13)[0])
    with pytest.raises(ValueError, match="3 seeds for 2 envs"):
        envs.reset(seed=[1, 2, 3])
    envs.close()
    single.close()


def test_the_native_baseline_steps_the_room_it_is_given_and_refuses_a_partial_row():
    from playroom import _room

    room = _room.Room(SMOKE, [], 0)
    actions = np.random.default_rng(0).uniform(-1, 1, (30, room.action_dim)).astype("<f4")
    assert room.native_steps_per_s(actions.tobytes()) > 0
    with pytest.raises(ValueError, match="float32"):
        room.native_steps_per_s(actions.tobytes()[:-1])
    room.step([0.0] * room.action_dim)  # still usable: the scene goes on


# On cpu the single env draws with GL (the profile's backend) and a vector env's rooms on threads
# with lavapipe, which they need to run in parallel: the frames must still be the same bytes.
@pytest.mark.parametrize("config", [SMOKE, CPU])
@pytest.mark.parametrize("workers", playroom.env.WORKERS)
def test_the_vector_env_steps_every_room_as_a_single_env_would(config, workers):
    # More rooms than cores, so each worker's share holds several rooms; every room its own seed.
    seeds = [11, 12, 13, 14, 15]
    n = len(seeds)
    envs = playroom.PlayroomVectorEnv(n, config=config, workers=workers)
    singles = [playroom.PlayroomEnv(config) for _ in seeds]
    obs, _ = envs.reset(seed=seeds)
    for i, (env, seed) in enumerate(zip(singles, seeds)):
        assert np.array_equal(obs[i], env.reset(seed=seed)[0]), f"room {i}'s first frame"
    rng = np.random.default_rng(3)
    for step in range(12):
        actions = rng.uniform(-1, 1, (n, envs.single_action_space.shape[0])).astype(np.float32)
        obs, _, _, truncated, info = envs.step(actions)
        for i, env in enumerate(singles):
            o, _, _, t, single = env.step(actions[i])
            assert np.array_equal(obs[i], o), f"room {i}, step {step}: frames differ"
            assert bool(truncated[i]) == t
            assert (info["play"][i], info["n_in_view"][i], info["n_actionable"][i]) == (single["play"], single["n_in_view"], single["n_actionable"])
            assert info["mean_distance"][i] == pytest.approx(single["mean_distance"], abs=1e-6)
            assert np.array_equal(info["masked_action"][i], single["masked_action"])
        if truncated.any():
            break
    envs.close()
    for env in singles:
        env.close()


def worker_processes():
    """This process's children (the vector env's worker processes)."""
    kids = set()
    for task in Path("/proc/self/task").iterdir():
        kids.update(int(p) for p in (task / "children").read_text().split())
    return kids


def test_a_dead_worker_process_is_a_clear_error_and_close_leaves_nothing_behind():
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one core: the vector env starts no worker")
    before, others = set(os.listdir("/dev/shm")), worker_processes()
    envs = playroom.PlayroomVectorEnv(2, config=SMOKE)
    envs.reset(seed=1)
    workers = worker_processes() - others
    assert len(workers) == 2, "one worker process per core"
    assert set(os.listdir("/dev/shm")) == before, "the shared files are unlinked once both sides map them"
    os.kill(min(workers), signal.SIGKILL)
    with pytest.raises(RuntimeError, match="room worker process exited"):
        envs.step(np.zeros((2, 8), np.float32))
    envs.close()
    assert not worker_processes() & workers
    envs = playroom.PlayroomVectorEnv(2, config=SMOKE)
    envs.reset(seed=1)
    workers = worker_processes() - others
    envs.close()
    assert not worker_processes() & workers, "close stops the workers"



def test_torch_and_its_triton_load_beside_the_rooms():
    # Mesa's GL driver in this process would make torch's triton crash when it loads (a segfault in
    # LLVM's option registry, on `import triton` or an optimizer's first step): rooms in the
    # user's process draw with lavapipe, the vector env's worker processes with the profile's GL.
    code = f"""
import torch, playroom
env = playroom.PlayroomEnv({CPU!r}); env.reset(seed=0)
envs = playroom.PlayroomVectorEnv(2, config={CPU!r}); envs.reset(seed=0)
threads = playroom.PlayroomVectorEnv(2, config={CPU!r}, workers="threads"); threads.reset(seed=0)
m = torch.nn.Linear(3, 3); opt = torch.optim.Adam(m.parameters()); m(torch.ones(3)).sum().backward(); opt.step()
import triton
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), f"exit {out.returncode}: {out.stderr[-2000:]}"
