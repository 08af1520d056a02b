"""Transition policy: the maths of DGPPO against hand-computed answers and a brute-force
reference, the invariances of the state graph, the environment's contract, the inference API."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from semnav.errors import ConfigError
from semnav.policy.dgppo import DGPPOConfig, Trainer, constrained_advantage
from semnav.policy.env import EnvConfig, TransitionVecEnv, make_pool
from semnav.policy.inference import TransitionPolicy, export_policy
from semnav.policy.networks import Actor, Critic
from semnav.policy.observation import N_NODES, NODE_DIM, agent_dim, build_observation, obs_dim
from semnav.policy.rollout import Carry, collect, gae, max_backup_target
from semnav.policy.tasks import landmark_transitions, pose_tasks
from semnav.sensors.scan import ScanSpec
from semnav.sim.labeller import GroundTruthLabeller
from semnav.vocabulary import BEHAVIOUR_ID as B
from semnav.world import make_scenario

SPEC = ScanSpec()


# ---------------------------------------------------------------- GAE -------------------
def test_gae_hand_computed():
    r = np.array([[1.0], [1.0], [1.0]])
    zeros = np.zeros_like(r)
    no = np.zeros_like(r, dtype=bool)
    adv, ret = gae(r, zeros, zeros, no, no, gamma=0.5, lam=1.0)
    np.testing.assert_allclose(adv[:, 0], [1.75, 1.5, 1.0])
    # lam = 0: one-step TD errors r + gamma V' - V with a constant value V = 2.
    v = np.full_like(r, 2.0)
    adv, ret = gae(r, v, v, no, no, gamma=0.5, lam=0.0)
    np.testing.assert_allclose(adv[:, 0], [1 + 1 - 2] * 3)
    np.testing.assert_allclose(ret, adv + v)


def test_gae_truncation_bootstraps_to_one_over_one_minus_gamma():
    """Reward 1 forever, cut by a time limit: with the exact value 1/(1-gamma) everywhere,
    every advantage is zero and every return is 1/(1-gamma) (SB3 tests/test_gae.py)."""
    gamma, t_len = 0.9, 5
    value = 1.0 / (1.0 - gamma)
    r = np.ones((t_len, 1))
    v = np.full((t_len, 1), value)
    term = np.zeros((t_len, 1), bool)
    trunc = np.zeros((t_len, 1), bool)
    trunc[-1] = True
    adv, ret = gae(r, v, v, term, trunc, gamma, 0.95)
    np.testing.assert_allclose(adv, 0.0, atol=1e-12)
    np.testing.assert_allclose(ret, value)
    # The same step terminated instead: no bootstrap, the last return is the reward alone.
    adv, ret = gae(r, v, v, trunc, term, gamma, 0.95)
    assert ret[-1, 0] == pytest.approx(1.0)


def test_gae_episode_boundary_stops_the_sum():
    r = np.array([[1.0], [5.0]])
    z = np.zeros_like(r)
    term = np.array([[True], [False]])
    adv, _ = gae(r, z, z, term, np.zeros_like(term), gamma=0.9, lam=1.0)
    np.testing.assert_allclose(adv[:, 0], [1.0, 5.0])


# ---------------------------------------------------------------- Vh target -------------
def _reference_target(h, vh, next_vh, done, gamma, lam):
    """Brute force: every n-step return G^(n)_t by explicit recursion, then the
    lambda-weighted sum, weight lam^(N-1) on the longest (N = steps to the data's end)."""
    t_len, n = h.shape
    out = np.zeros((t_len, n))
    for e in range(n):
        for t in range(t_len):
            # steps available until the episode or the data ends
            end = t
            while end < t_len - 1 and not done[end, e]:
                end += 1
            big_n = end - t + 1

            def g(k, m):  # G^(m) at step k; past the last step every return is the bootstrap
                if m == 0:
                    return vh[k, e]
                inner = next_vh[k, e] if k == end else g(k + 1, m - 1)
                return max(h[k, e], (1 - gamma) * h[k, e] + gamma * inner)

            returns = [g(t, m) for m in range(1, big_n + 1)]
            w = [(1 - lam) * lam ** (m - 1) for m in range(1, big_n)] + [lam ** (big_n - 1)]
            out[t, e] = float(np.dot(w, returns))
    return out


def test_max_backup_one_step_by_hand():
    h = np.array([[-1.0], [0.5], [-1.0]])
    vh = np.full((3, 1), -0.8)
    next_vh = np.full((3, 1), -0.8)
    done = np.zeros((3, 1), bool)
    q = max_backup_target(h, vh, next_vh, done, gamma=0.9, lam=0.0)
    np.testing.assert_allclose(q[:, 0], [max(-1, 0.1 * -1 + 0.9 * -0.8), 0.5, max(-1, -0.1 - 0.72)])


def test_max_backup_matches_brute_force_with_episode_ends():
    rng = np.random.default_rng(3)
    t_len, n = 7, 4
    h = rng.uniform(-1, 1, (t_len, n))
    vh = rng.uniform(-1, 1, (t_len, n))
    next_vh = np.concatenate([vh[1:], rng.uniform(-1, 1, (1, n))])
    done = rng.random((t_len, n)) < 0.25
    next_vh[done] = rng.uniform(-1, 1, done.sum())  # bootstraps of the states reached at episode ends
    for lam in (0.0, 0.5, 0.95, 1.0):
        np.testing.assert_allclose(max_backup_target(h, vh, next_vh, done, 0.9, lam),
                                   _reference_target(h, vh, next_vh, done, 0.9, lam), atol=1e-12)


def test_max_backup_is_max_of_future_cost_when_gamma_is_one():
    h = np.array([[-1.0], [-0.6], [0.7], [-1.0], [-0.9]])
    boot = np.full((5, 1), -1.0)
    q = max_backup_target(h, boot, boot, np.zeros((5, 1), bool), gamma=1.0, lam=1.0)
    np.testing.assert_allclose(q[:, 0], [0.7, 0.7, 0.7, -0.9, -0.9])


# ---------------------------------------------------------------- CBF mask --------------
def test_cbf_mask_keeps_task_advantage_only_where_condition_holds():
    adv_l = np.array([1.0, -1.0, 3.0, -3.0])
    d = np.array([-0.5, 0.0, 0.2, 1.0])
    a = constrained_advantage(adv_l, d, eps=0.01, nu=2.0)
    norm = (adv_l - adv_l.mean()) / (adv_l.std() + 1e-8)
    # D <= 0: the normalised task advantage (plus the eps-band penalty where -eps < D <= 0).
    assert a[0] == pytest.approx(norm[0])
    assert a[1] == pytest.approx(norm[1] - 2.0 * 0.01)
    # D > 0: no task term, only the push -nu * (D + eps) to reduce the violation.
    assert a[2] == pytest.approx(-2.0 * 0.21)
    assert a[3] == pytest.approx(-2.0 * 1.01)


# ---------------------------------------------------------------- graph invariances -----
def _random_obs(n=16, seed=0):
    rng = np.random.default_rng(seed)
    scan = rng.uniform(0.3, SPEC.range_max, (n, SPEC.n_beams))
    scan[:, ::5] = SPEC.range_max  # some beams with no return
    return build_observation(scan, rng.normal(size=(n, 2)), rng.uniform(-3, 3, n), rng.integers(0, 11, n),
                             rng.integers(0, 11, n), rng.integers(0, 11, n), rng.uniform(-3, 3, n), SPEC, 2.0)


def test_networks_are_invariant_to_obstacle_node_order():
    torch.manual_seed(0)
    obs = _random_obs()
    a = agent_dim(SPEC)
    perm = np.random.default_rng(1).permutation(N_NODES)
    nodes = obs[:, a:].reshape(len(obs), N_NODES, NODE_DIM)[:, perm]
    shuffled = np.concatenate([obs[:, :a], nodes.reshape(len(obs), -1)], axis=1)
    actor, critic = Actor(a), Critic(a)
    with torch.no_grad():
        m0, _ = actor(torch.from_numpy(obs))
        m1, _ = actor(torch.from_numpy(shuffled))
        torch.testing.assert_close(m0, m1, atol=1e-6, rtol=0)
        torch.testing.assert_close(critic(torch.from_numpy(obs)), critic(torch.from_numpy(shuffled)),
                                   atol=1e-6, rtol=0)


def test_observation_is_rotation_invariant_and_bounded():
    rng = np.random.default_rng(2)
    n = 8
    scan = rng.uniform(0.0, SPEC.range_max, (n, SPEC.n_beams))
    vel, yaw, bearing = rng.normal(size=(n, 2)), rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    ids = rng.integers(0, 11, (3, n))
    o1 = build_observation(scan, vel, yaw, *ids, bearing, SPEC, 2.0)
    phi = 1.234
    c, s = np.cos(phi), np.sin(phi)
    vel2 = vel @ np.array([[c, s], [-s, c]])
    o2 = build_observation(scan, vel2, yaw + phi, *ids, bearing + phi, SPEC, 2.0)
    np.testing.assert_allclose(o1, o2, atol=1e-5)
    assert o1.shape == (n, obs_dim(SPEC)) and o1.dtype == np.float32
    assert np.all(np.abs(o1[:, 4:]) <= 1.0 + 1e-6)


# ---------------------------------------------------------------- tasks and env ---------
def test_landmark_transitions_cover_in_through_and_out():
    names = {(a, b) for a, b in landmark_transitions("bridge")}
    for pair in [("road", "approach_bridge"), ("approach_bridge", "on_bridge"), ("on_bridge", "exit_bridge"),
                 ("exit_bridge", "road"), ("exit_bridge", "open_space"), ("open_space", "approach_bridge")]:
        assert (B[pair[0]], B[pair[1]]) in names
    inter = set(landmark_transitions("intersection"))
    assert (B["enter_intersection"], B["in_intersection"]) in inter
    assert (B["in_intersection"], B["exit_intersection"]) in inter


@pytest.mark.parametrize("landmark", ["bridge", "building", "intersection"])
def test_spawn_points_are_clear_and_labelled_start(landmark):
    world = make_scenario(landmark, 5)
    tasks = pose_tasks(world, landmark, np.random.default_rng(0))
    assert len({(t.start, t.goal) for t in tasks}) >= 4
    lab = GroundTruthLabeller(world)
    for t in tasks:
        assert world.clearance_ok(t.spawns, 0.5).all()
        assert (lab(t.spawns, np.full(len(t.spawns), t.bearing)) == t.start).all()


def _tiny_env(seed=0, n=8):
    cfg = EnvConfig(landmark="bridge", clutter=2)
    pool = make_pool(cfg, [1, 2])
    return TransitionVecEnv(cfg, pool, n, np.random.default_rng(seed))


def test_env_seeded_reset_repeats_and_stays_in_bounds():
    o1, h1 = _tiny_env(7).reset()
    o2, h2 = _tiny_env(7).reset()
    np.testing.assert_array_equal(o1, o2)
    env = _tiny_env(7)
    obs, h = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        res = env.step(rng.uniform(-1, 1, (env.n, 2)))
        assert np.all(np.abs(res.obs) <= 1.0 + 1e-6) and np.all(np.abs(res.h) <= 1.0)
        assert not np.any(res.terminated & res.truncated)
        assert np.all(res.final_h[res.unsafe] == 1.0)


def test_ppo_ratio_is_one_before_the_first_update(tmp_path):
    cfg = DGPPOConfig(n_envs=8, n_steps=8, env=EnvConfig(landmark="bridge", clutter=0))
    trainer = Trainer(cfg, tmp_path, progress=False)
    env = _tiny_env(0)
    obs, h = env.reset()
    rollout, _ = collect(env, Carry(obs, h, np.zeros(env.n)), trainer.actor, trainer.vl, trainer.vh, 8,
                         torch.Generator().manual_seed(0))
    with torch.no_grad():
        o = torch.from_numpy(rollout.obs.reshape(-1, obs.shape[1]))
        a = torch.from_numpy(rollout.actions.reshape(-1, 2))
        logp = trainer.actor.dist(o).log_prob(a).sum(-1)
    ratio = torch.exp(logp - torch.from_numpy(rollout.logp.reshape(-1)))
    torch.testing.assert_close(ratio, torch.ones_like(ratio), atol=1e-5, rtol=0)


# ---------------------------------------------------------------- inference API ---------
def test_export_load_and_act(tmp_path):
    cfg = DGPPOConfig(n_envs=8, n_steps=8, env=EnvConfig(landmark="bridge", clutter=0))
    trainer = Trainer(cfg, tmp_path / "run", progress=False)
    (tmp_path / "run").mkdir()
    trainer.save_checkpoint()
    export_policy(tmp_path / "run", tmp_path / "policy", command="semnav policy train ...")
    pol = TransitionPolicy.load(tmp_path / "policy")
    n = 5
    rng = np.random.default_rng(0)
    args = (rng.uniform(0.5, 15, (n, 36)), rng.normal(size=(n, 2)), rng.uniform(-3, 3, n),
            np.full(n, B["road"]), np.full(n, B["road"]), np.full(n, B["approach_bridge"]), rng.uniform(-3, 3, n))
    a1, a2 = pol.act(*args), pol.act(*args)
    assert a1.shape == (n, 2) and a1.dtype == np.float32
    np.testing.assert_array_equal(a1, a2)
    assert np.all(np.abs(a1) <= 2.0 * np.sqrt(2) + 1e-6)
    # The same robot state rotated with the world gives the same command, rotated.
    phi = 0.7
    c, s = np.cos(phi), np.sin(phi)
    rot = np.array([[c, s], [-s, c]])
    a3 = pol.act(args[0], args[1] @ rot, args[2] + phi, *args[3:6], args[6] + phi)
    np.testing.assert_allclose(a3, a1 @ rot, atol=1e-4)


@pytest.mark.parametrize("landmark", ["bridge", "building", "intersection"])
def test_shipped_policies_load(landmark):
    pol = TransitionPolicy.load_default(landmark)
    assert pol.landmark == landmark
    assert pol.manifest["command"].startswith("semnav policy train")


def test_cli_rejects_bad_transition_names(capsys):
    from semnav.cli import main

    assert main(["policy", "eval", "--landmark", "bridge", "--transitions", "road-open_space"]) == 2
    assert main(["policy", "eval", "--landmark", "bridge", "--transitions", "road:moon"]) == 2
    assert "FROM:TO" in capsys.readouterr().err


def test_observed_labels_come_from_the_hook_and_unknown_keeps_the_last():
    """A classifier hook replaces the observed C_t (rewards keep the truth); a scan it calls
    unknown (-1) shows the previous observed label, or the truth right after a reset."""
    with pytest.raises(ConfigError, match="observed_labels"):
        EnvConfig(observed_labels="oracle")
    cfg = EnvConfig(landmark="bridge", clutter=2)
    pool = make_pool(cfg, [1, 2])
    replies = iter([np.full(4, B["road"]), np.full(4, -1), np.array([-1, 3, -1, 3])])
    env = TransitionVecEnv(cfg, pool, 4, np.random.default_rng(0), classifier=lambda scan, yaw: next(replies))
    seen = []
    real = env._labels

    def spy(step):
        seen.append(real(step))
        return seen[-1]

    env._labels = spy
    env.reset()
    env.step(np.zeros((4, 2)))
    env.step(np.zeros((4, 2)))
    road = B["road"]
    assert np.all(seen[0] == road) and np.all(seen[1] == road)
    assert list(seen[2]) == [road, 3, road, 3]


def test_moving_agents_walk_the_training_worlds_and_the_lidar_sees_them():
    cfg = EnvConfig(landmark="bridge", clutter=0, moving_agents=3)
    pool = make_pool(cfg, [1])
    assert pool[0].dynamic is not None and len(pool[0].dynamic.paths) == 3
    assert make_pool(EnvConfig(landmark="bridge", clutter=0), [1])[0].dynamic is None
    env = TransitionVecEnv(cfg, pool, 1, np.random.default_rng(0))
    env.reset()
    agent = pool[0].dynamic.disks(env.sim.t)[0]
    # A robot 1.5 m east of the first agent, facing it: beam 0 ends on the agent's disk.
    env.sim.reset_robots(np.array([0]), agent[None, :2] + [[1.5, 0.0]], np.array([np.pi]))
    scan = env.sim.sense().scan[0]
    assert scan[0] == pytest.approx(1.5 - agent[2], abs=0.05)
    with pytest.raises(ConfigError, match="moving_agents"):
        EnvConfig(moving_agents=-1)


def test_spawns_draw_speed_and_heading_within_their_ranges():
    """--spawn-speed / --spawn-yaw-noise: start speed in [0, x] along a heading within +-y
    of the task's bearing, both ranges actually used (a robot arriving at a turn)."""
    cfg = EnvConfig(landmark="intersection", spawn_speed_max=2.0, spawn_yaw_noise_deg=90.0)
    pool = make_pool(cfg, [0, 1])
    env = TransitionVecEnv(cfg, pool, 256, np.random.default_rng(0))
    env.reset()
    speed = np.linalg.norm(env.sim.vel, axis=1)
    off = np.abs(np.angle(np.exp(1j * (np.arctan2(env.sim.vel[:, 1], env.sim.vel[:, 0]) - env.bearing_true))))
    assert speed.max() <= 2.0 and speed.max() > 1.8
    assert off.max() <= np.deg2rad(90.0) + 1e-9 and off.max() > np.deg2rad(75.0)


def test_an_exit_is_reached_only_through_the_arm_the_bearing_points_to():
    """A 4-way junction: each in -> exit task's goal is one arm. A robot heading out of
    another arm reads exit_intersection too, but has not reached the goal."""
    from tests.worlds import cross_intersection

    world = cross_intersection()
    tasks = [t for t in pose_tasks(world, "intersection", np.random.default_rng(0))
             if (t.start, t.goal) == (B["in_intersection"], B["exit_intersection"])]
    assert len(tasks) >= 3
    from semnav.policy.env import PosedWorld

    cfg = EnvConfig(landmark="intersection")
    pool = [PosedWorld(world, {(t.start, t.goal): [t] for t in tasks[:1]})]
    env = TransitionVecEnv(cfg, pool, 1, np.random.default_rng(0))
    env.reset()
    task = tasks[0]
    heading = np.array([np.cos(task.bearing), np.sin(task.bearing)])
    lab = GroundTruthLabeller(world)
    for turn, expect in ((0.0, True), (np.pi / 2, False), (-np.pi / 2, False)):
        c, s = np.cos(turn), np.sin(turn)
        direction = np.array([c * heading[0] - s * heading[1], s * heading[0] + c * heading[1]])
        point = 10.0 * direction  # 10 m out along an arm, past the 8 m core
        yaw = np.arctan2(direction[1], direction[0])
        assert lab(point[None], np.array([yaw]))[0] == B["exit_intersection"]
        env.sim.reset_robots(np.array([0]), point[None], np.array([yaw]))
        assert bool(env._in_goal_area()[0]) is expect
