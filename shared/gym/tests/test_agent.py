"""A trained agent in PyTorch (`playroom.agent`) against the Rust actor's policy: the same σ for the
same frames and candidates, and actions of the right kind."""

import subprocess
from pathlib import Path

import numpy as np
import pytest

import playroom
import playroom.agent

ROOT = Path(__file__).resolve().parents[3]
# A trained curious agent that is committed with its newest checkpoint (cpu profile, T = 40).
RUN = ROOT / "results" / "cpu" / "ladder" / "R1-ID-SP-s0"
BIN = ROOT / "target" / "release"


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    out = tmp_path_factory.mktemp("agent") / "weights.safetensors"
    subprocess.run([str(BIN / "learner"), "export", "--run-dir", str(RUN), "--out", str(out)], check=True, capture_output=True)
    return out


def test_the_python_agent_scores_candidates_as_the_rust_actor_does(weights, tmp_path):
    agent = playroom.agent.load(RUN, weights=weights)
    assert agent.curious and agent.candidates == 1000 and agent.models.T == 40
    env = playroom.PlayroomEnv(agent.config_path)
    rng = np.random.default_rng(0)
    frames = [env.reset(seed=3)[0]]
    for _ in range(6):
        frames.append(env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))[0])
    prev, cur = frames[-2], frames[-1]
    candidates = rng.uniform(-1, 1, (64, env.action_space.shape[0])).astype(np.float32)
    ours = agent.scores(prev, cur, candidates).numpy()
    (tmp_path / "frames.bin").write_bytes(np.stack([prev, cur]).tobytes())
    (tmp_path / "candidates.bin").write_bytes(candidates.astype("<f4").tobytes())
    subprocess.run(
        [str(BIN / "actor"), "score", "--config", agent.config_path, "--weights", str(weights), "--frames", str(tmp_path / "frames.bin"),
         "--candidates", str(tmp_path / "candidates.bin"), "--out", str(tmp_path / "sigma.bin")],
        check=True, capture_output=True,
    )
    theirs = np.frombuffer((tmp_path / "sigma.bin").read_bytes(), "<f4")
    assert theirs.shape == (64,) and 0 <= theirs.min() and theirs.max() <= 40
    np.testing.assert_allclose(ours, theirs, atol=1e-3, rtol=0)
    assert theirs.max() - theirs.min() > 1e-3, "candidates the self-model tells apart, or the test proves little"
    env.close()


def test_the_agent_acts_in_the_env_with_actions_of_its_space(weights):
    agent = playroom.agent.load(RUN, weights=weights)
    env = playroom.PlayroomEnv(agent.config_path)
    obs, _ = env.reset(seed=1)
    agent.reset()
    for _ in range(5):
        action = agent.act(obs)
        assert action.shape == env.action_space.shape and env.action_space.contains(action.astype(np.float32))
        obs, *_ = env.step(action)
    env.close()
    with pytest.raises(FileNotFoundError, match="learner export"):
        playroom.agent.load(RUN, weights=RUN / "nothing.safetensors")
