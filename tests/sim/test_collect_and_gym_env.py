import numpy as np

from semnav.sim.collect import behaviour_histogram, collect
from semnav.sim.labeller import GroundTruthLabeller
from semnav.vocabulary import BEHAVIOURS
from semnav.world import make_town


def test_collect_is_seeded_and_labels_match_poses():
    world = make_town("suburban", 0)
    a = collect(world, robots=6, steps=150, seed=3, progress=False)
    b = collect(world, robots=6, steps=150, seed=3, progress=False)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    n = 6 * 150
    assert all(len(v) == n for v in a.values())
    relabel = GroundTruthLabeller(world)(a["pose"][:, :2].astype(float), a["pose"][:, 2].astype(float))
    assert (relabel == a["behaviour"]).mean() > 0.99  # float32 poses may flip a boundary point
    assert a["collided"].mean() < 0.01


def test_collect_covers_the_vocabulary():
    world = make_town("suburban", 0)
    data = collect(world, robots=16, steps=1500, seed=0, progress=False)
    hist = behaviour_histogram(data["behaviour"])
    assert set(hist) == set(BEHAVIOURS)
    assert min(hist.values()) > 0.005, hist


def test_gym_env_passes_the_checker_and_repeats_with_a_seed():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import semnav.sim.gym_env  # noqa: F401  (registers the id)

    env = gym.make("semnav/Navigate-v0", world="intersection", world_seed=2)
    check_env(env.unwrapped, skip_render_check=True)
    o1, i1 = env.reset(seed=7)
    o2, i2 = env.reset(seed=7)
    np.testing.assert_array_equal(o1["scan"], o2["scan"])
    np.testing.assert_array_equal(i1["pose"], i2["pose"])
    assert env.observation_space.contains(o1)
    obs, reward, terminated, truncated, info = env.step(np.array([2.0, 0.0], dtype=np.float32))
    assert env.observation_space.contains(obs)
    assert info["behaviour_name"] in BEHAVIOURS
