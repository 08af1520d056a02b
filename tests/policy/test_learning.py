"""Small real DGPPO runs: a trivial transition is learned, and a run killed with SIGKILL
resumes from its checkpoint to the same final state as an uninterrupted run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file

from semnav.policy.dgppo import DGPPOConfig, Trainer
from semnav.policy.env import EnvConfig
from semnav.policy.inference import TransitionPolicy, evaluate
from semnav.vocabulary import BEHAVIOUR_ID as B

# Leaving a bridge end onto the road: go forward along the bearing. No clutter, exact bearing,
# standing start, so the untrained (zero-mean) policy almost never gets there in time.
TRIVIAL = EnvConfig(landmark="bridge", transitions=((B["exit_bridge"], B["road"]),), max_steps=100, clutter=0,
                    bearing_noise_deg=0.0, spawn_speed_max=0.0, spawn_yaw_noise_deg=0.0)


def test_trivial_transition_is_learned(tmp_path):
    cfg = DGPPOConfig(iterations=40, n_envs=32, n_steps=32, pool_size=8, worlds_per_segment=8,
                      checkpoint_every=40, env=TRIVIAL)
    trainer = Trainer(cfg, tmp_path, progress=False)
    policy = TransitionPolicy(trainer.actor, TRIVIAL)
    before = evaluate(policy, episodes=64, n_worlds=16)
    trainer.train()
    after = evaluate(policy, episodes=64, n_worlds=16)
    assert before["success"] < 0.2
    assert after["success"] > 0.8, after
    assert after["collision"] < 0.1


_SCRIPT = """
import sys
from semnav.policy.dgppo import DGPPOConfig, train
from semnav.policy.env import EnvConfig
cfg = DGPPOConfig(iterations={iterations}, n_envs=8, n_steps=8, pool_size=4, worlds_per_segment=2,
                  checkpoint_every=2, env=EnvConfig(landmark="bridge", clutter=2))
train(cfg, sys.argv[1], resume=True, progress=False)
"""


def _run(out: Path, iterations: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _SCRIPT.format(iterations=iterations), str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _iteration(out: Path) -> int:
    path = out / "checkpoint" / "state.json"
    return json.loads(path.read_text())["iteration"] if path.is_file() else 0


def test_sigkill_then_resume_matches_an_uninterrupted_run(tmp_path):
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    p = _run(straight, 8)
    assert p.wait(timeout=300) == 0, p.stderr.read().decode()

    # The same run, killed -9 as soon as its first checkpoint (iteration 2 of 8) is on disk.
    p = _run(killed, 8)
    deadline = time.time() + 300
    while _iteration(killed) < 2 and time.time() < deadline and p.poll() is None:
        time.sleep(0.02)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    at_kill = _iteration(killed)
    assert 2 <= at_kill < 8, "the run ended before it could be killed"
    p = _run(killed, 8)
    assert p.wait(timeout=300) == 0, p.stderr.read().decode()
    assert _iteration(killed) == 8
    a = load_file(str(straight / "checkpoint" / "state.safetensors"))
    b = load_file(str(killed / "checkpoint" / "state.safetensors"))
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    rows_a = (straight / "metrics.csv").read_text().splitlines()
    rows_b = (killed / "metrics.csv").read_text().splitlines()
    assert len(rows_a) == len(rows_b) == 9
    # The same learning signal row by row (wall time apart).
    for ra, rb in zip(rows_a[1:], rows_b[1:]):
        fa, fb = ra.split(","), rb.split(",")
        assert fa[:2] == fb[:2] and fa[3:] == fb[3:]
