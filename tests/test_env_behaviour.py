"""Geometry, collisions, bad input and rendering of the environment."""

import numpy as np
import pytest

import recursive_crowd_env
from recursive_crowd_env import state_vector as sv
from recursive_crowd_env.constants import COLLISION_DISTANCE
from recursive_crowd_env.gait import JOINT_LIMITS, JOINT_NAMES, NEUTRAL_POSE


def custom(starts, goals, speeds, headings=None, initial_speeds=None, **kw):
    return recursive_crowd_env.parallel_env(
        scenario="custom",
        scenario_kwargs={"starts": starts, "goals": goals, "speeds": speeds,
                         "headings": headings, "initial_speeds": initial_speeds}, **kw)


def still(env):
    return {a: np.zeros(3, np.float32) for a in env.agents}


# -- geometry ----------------------------------------------------------------------------
def test_walker_to_my_left_has_positive_y():
    env = custom([[0, 0], [0, 1.5]], [[5, 0], [5, 1.5]], [1, 1], initial_speeds=[0, 0])
    obs, infos = env.reset(seed=0)
    assert infos["walker_0"]["target"] == "walker_1"
    x, y, rel = obs["walker_0"][23:26]
    assert abs(x) < 1e-6 and y == pytest.approx(1.5) and rel == pytest.approx(0.0)
    x1, y1, _ = obs["walker_1"][23:26]
    assert y1 == pytest.approx(-1.5)


def test_heading_and_yaw_rate_signs():
    env = custom([[0, 0], [10, 10]], [[5, 0], [15, 10]], [1, 1], initial_speeds=[0, 0])
    env.reset(seed=0)
    for _ in range(50):
        obs, _, _, _, infos = env.step({"walker_0": np.array([0, 0, 1.0], np.float32),
                                        "walker_1": np.zeros(3, np.float32)})
    assert obs["walker_0"][2] == pytest.approx(1.0, abs=1e-6)  # counter-clockwise positive
    assert 0.3 < infos["walker_0"]["heading"] < 0.5
    # Moving forward at heading h goes along (cos h, sin h).
    env2 = custom([[0, 0], [10, 10]], [[0, 5], [15, 10]], [1, 1], initial_speeds=[0, 0])
    env2.reset(seed=0)
    for _ in range(100):
        _, _, _, _, infos = env2.step({"walker_0": np.array([1.0, 0, 0], np.float32),
                                       "walker_1": np.zeros(3, np.float32)})
    pos = infos["walker_0"]["position"]
    assert pos[1] > 0.5 and abs(pos[0]) < 1e-6


def test_lateral_command_moves_left():
    env = custom([[0, 0], [10, 10]], [[5, 0], [15, 10]], [1, 1], initial_speeds=[0, 0])
    env.reset(seed=0)
    for _ in range(100):
        obs, _, _, _, infos = env.step({"walker_0": np.array([0, 0.4, 0], np.float32),
                                        "walker_1": np.zeros(3, np.float32)})
    assert infos["walker_0"]["position"][1] > 0.3
    assert obs["walker_0"][1] == pytest.approx(0.4, abs=1e-5)


def test_accelerations_are_bounded():
    env = custom([[0, 0], [10, 10]], [[9, 0], [15, 10]], [1, 1], initial_speeds=[0, 0])
    env.reset(seed=0)
    speeds = []
    for _ in range(100):
        _, _, _, _, infos = env.step({"walker_0": np.array([2.0, 0, 0], np.float32),
                                      "walker_1": np.zeros(3, np.float32)})
        speeds.append(np.hypot(*infos["walker_0"]["velocity"]))
    accel = np.diff([0.0] + speeds) / 0.01
    assert accel.max() <= 3.0 + 1e-6
    assert speeds[-1] == pytest.approx(2.0)


def test_out_of_bounds_actions_are_clipped():
    env = custom([[0, 0], [10, 10]], [[9, 0], [15, 10]], [1, 1], initial_speeds=[0, 0])
    env.reset(seed=0)
    for _ in range(200):
        obs, *_ = env.step({"walker_0": np.array([50.0, -9.0, 0.0], np.float32),
                            "walker_1": np.array([0.0, 0.0, -30.0], np.float32)})
    np.testing.assert_allclose(obs["walker_0"][:3], [2.0, -0.5, 0.0], atol=1e-5)
    assert obs["walker_1"][2] == pytest.approx(-2.0)


def test_observations_inside_space_every_step():
    env = recursive_crowd_env.parallel_env(scenario="circle", scenario_kwargs={"n_agents": 8},
                                           partner_frame="reference")
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    space = env.observation_space("walker_0")
    for _ in range(400):
        for o in obs.values():
            assert space.contains(o)
        obs, *_ = env.step({a: rng.uniform(-3, 3, 3).astype(np.float32) for a in env.agents})


def test_joints_named_neutral_at_rest_and_within_limits():
    assert len(JOINT_NAMES) == 20 and len(set(JOINT_NAMES)) == 20
    env = custom([[0, 0], [10, 10]], [[9, 0], [15, 10]], [1, 1], initial_speeds=[0, 0])
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs["walker_1"][3:23], NEUTRAL_POSE, atol=1e-6)
    for _ in range(150):
        obs, *_ = env.step({"walker_0": np.array([1.3, 0, 0], np.float32),
                            "walker_1": np.zeros(3, np.float32)})
    q = obs["walker_0"][3:23]
    assert np.all(q >= JOINT_LIMITS[:, 0] - 1e-6) and np.all(q <= JOINT_LIMITS[:, 1] + 1e-6)
    assert np.ptp(q) > 0.5  # walking moves the legs


def test_no_target_does_not_look_like_collision():
    env = custom([[0, 0], [8, 8]], [[5, 0], [9, 8]], [1, 1])
    obs, infos = env.reset(seed=0)
    assert not infos["walker_0"]["has_target"] and infos["walker_0"]["target"] is None
    np.testing.assert_allclose(obs["walker_0"][23:26], sv.NO_PARTNER)
    assert np.hypot(*obs["walker_0"][23:25]) > 2 * COLLISION_DISTANCE


def test_target_is_earliest_collision_not_nearest():
    # walker_1 is nearer but walks away in parallel; walker_2 comes straight at walker_0.
    env = custom([[0, 0], [0, 1.0], [2.2, 0.0]], [[6, 0], [6, 1.0], [-6, 0.0]], [1, 1, 1])
    _, infos = env.reset(seed=0)
    assert infos["walker_0"]["target"] == "walker_2"
    assert set(infos["walker_0"]["neighbours"]) == {"walker_1", "walker_2"}
    vec = infos["walker_0"]["neighbours"]["walker_2"]["state_vector"]
    assert vec.shape == (26,) and vec[23] == pytest.approx(2.2)  # walker_2 sees me 2.2 m ahead


def test_reference_frame_observation():
    env = custom([[0, 0], [2, 0.3]], [[5, 0], [-3, 0.3]], [1, 1], partner_frame="reference")
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs["walker_0"][23:26], [2.0, 0.3, np.pi], atol=1e-6)


# -- collisions --------------------------------------------------------------------------
def test_two_walkers_driven_into_each_other_count_one_collision():
    env = custom([[-2, 0], [2, 0]], [[8, 0], [-8, 0]], [1, 1])
    env.reset(seed=0)
    total = 0
    for _ in range(600):
        _, _, _, _, infos = env.step({a: np.array([1.0, 0, 0], np.float32) for a in env.agents})
        total += len(infos["walker_0"]["new_collisions"])
    assert total == 1
    assert infos["walker_0"]["collisions"] == infos["walker_1"]["collisions"] == 1
    # pymunk resolved the contact: the discs overlap by at most a couple of cm while pushing.
    assert np.hypot(*(infos["walker_0"]["position"] - infos["walker_1"]["position"])) > 0.48


def test_walkers_passing_at_0_6_m_count_none():
    env = custom([[-3, 0], [3, 0.6]], [[8, 0], [-8, 0.6]], [1, 1])
    env.reset(seed=0)
    dmin = np.inf
    for _ in range(600):
        if not env.agents:
            break
        _, _, _, _, infos = env.step({a: np.array([1.0, 0, 0], np.float32) for a in env.agents})
        assert not infos["walker_0"]["new_collisions"]
        if "walker_1" in infos["walker_0"]["neighbours"]:
            d = np.hypot(*(infos["walker_0"]["position"] - infos["walker_1"]["position"]))
            dmin = min(dmin, d)
    assert dmin == pytest.approx(0.6, abs=0.01)


def test_collision_penalty_in_reward():
    env = custom([[-0.6, 0], [0.6, 0]], [[8, 0], [-8, 0]], [1, 1], initial_speeds=[0, 0],
                 progress_reward=0.0, personal_space_penalty=0.0)
    env.reset(seed=0)
    rewards = []
    for _ in range(100):
        _, rew, *_ = env.step({a: np.array([1.0, 0, 0], np.float32) for a in env.agents})
        rewards.append(rew["walker_0"])
    assert min(rewards) == pytest.approx(-1.0) and sum(rewards) == pytest.approx(-1.0)


# -- bad input ---------------------------------------------------------------------------
def _snapshot(env):
    return env.state().copy(), env.num_steps


@pytest.mark.parametrize("bad, message", [
    ({"walker_0": np.array([np.nan, 0, 0]), "walker_1": np.zeros(3)}, "walker_0.*NaN"),
    ({"walker_0": np.zeros(3), "walker_1": np.array([np.inf, 0, 0])}, "walker_1.*infinity"),
    ({"walker_0": np.zeros(2), "walker_1": np.zeros(3)}, r"walker_0.*shape \(2,\)"),
    ({"walker_0": np.zeros((1, 3)), "walker_1": np.zeros(3)}, r"walker_0.*shape \(1, 3\)"),
    ({"walker_0": np.zeros(3)}, "missing action.*walker_1"),
    ({"walker_0": np.zeros(3), "walker_1": np.zeros(3), "ghost": np.zeros(3)}, "unknown.*ghost"),
    ({"walker_0": "fast", "walker_1": np.zeros(3)}, "walker_0.*not numeric"),
    ([np.zeros(3), np.zeros(3)], "must be a dict"),
])
def test_bad_actions_raise_and_change_nothing(bad, message):
    env = recursive_crowd_env.parallel_env(scenario="head_on")
    env.reset(seed=0)
    env.step(still(env))
    before = _snapshot(env)
    with pytest.raises(ValueError, match=message):
        env.step(bad)
    after = _snapshot(env)
    np.testing.assert_array_equal(before[0], after[0])
    assert before[1] == after[1]
    env.step(still(env))  # still usable


@pytest.mark.parametrize("kwargs, message", [
    ({"max_cycle": 10}, "unknown keyword.*max_cycle"),
    ({"max_cycles": 0}, "max_cycles"),
    ({"goal_radius": -1.0}, "goal_radius"),
    ({"sensing_radius": float("nan")}, "sensing_radius"),
    ({"partner_frame": "world"}, "partner_frame"),
    ({"render_mode": "ascii"}, "render_mode"),
    ({"scenario": "mall"}, "unknown scenario 'mall'"),
    ({"scenario": "circle", "scenario_kwargs": {"n_agents": 1}}, "n_agents"),
    ({"scenario": "circle", "scenario_kwargs": {"radius_m": 3}}, "unknown parameter.*radius_m"),
    ({"scenario": "head_on", "scenario_kwargs": {"speed_range": (1.5, 0.5)}}, "speed_range"),
    ({"scenario": "crossing", "scenario_kwargs": {"side": "up"}}, "side"),
])
def test_bad_arguments_raise_value_error_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=message):
        recursive_crowd_env.parallel_env(**kwargs)


def test_unknown_agent_in_spaces():
    env = recursive_crowd_env.parallel_env()
    with pytest.raises(ValueError, match="unknown agent 'walker_9'"):
        env.observation_space("walker_9")
    assert env.observation_space("walker_0") is env.observation_space("walker_0")


# -- rendering ---------------------------------------------------------------------------
def test_render_fps_plays_in_real_time():
    from recursive_crowd_env import SingleRobotEnv
    from recursive_crowd_env.constants import DT

    env = recursive_crowd_env.parallel_env()
    fps, k = env.metadata["render_fps"], env.render_every
    assert k >= 1 and fps * k * DT == pytest.approx(1.0)
    assert SingleRobotEnv.metadata["render_fps"] == fps


def test_frames_draw_trails_names_and_time():
    from recursive_crowd_env.rendering import colour

    env = recursive_crowd_env.parallel_env(scenario="head_on", render_mode="rgb_array",
                                           render_size=240)
    env.reset(seed=0)
    first = env.render()
    walk = {a: np.array([1.2, 0.0, 0.0], np.float32) for a in env.agents}
    faded = (colour(0).astype(int) + 250) // 2  # walker_0's trail colour
    trail = []
    for _ in range(3):
        for _ in range(40):
            env.step(walk)
        trail.append(int((env.render() == faded).all(axis=2).sum()))
    later = env.render()
    # The trail grows behind the walker as it goes.
    assert 0 < trail[0] < trail[1] < trail[2]
    assert not (first == faded).all(axis=2).any()
    # The time, top left, changes with the steps; the names are drawn next to the discs.
    assert not np.array_equal(first[:14, :80], later[:14, :80])
    unnamed = env._renderer.draw(
        positions=env._physics.positions, headings=env._physics.headings,
        alive=env._physics.alive, goals=env._goals, targets=env._targets,
        half_size=env.layout.half_size, radius=env._physics.radius,
        goal_radius=env.goal_radius)
    assert (unnamed != later).any(axis=2).sum() > 50
    env.close()


def test_human_window_is_paced_to_real_time(monkeypatch):
    import time

    env = recursive_crowd_env.parallel_env(scenario="head_on", render_mode="human")
    shown = []
    monkeypatch.setattr("recursive_crowd_env.rendering.CrowdRenderer.show",
                        lambda self, frame: shown.append(time.perf_counter()))
    env.reset(seed=0)
    for _ in range(4 * env.render_every):
        env.step(still(env))
    assert len(shown) == 5  # reset, then a frame every render_every steps
    # Paced to a clock that does not drift: on average a frame per period, never a burst.
    period = env.render_every * env.dt
    assert shown[-1] - shown[0] >= 4 * period * 0.99
    assert min(np.diff(shown)) >= period * 0.5
    env.close()


def test_rgb_array_rendering_headless(tmp_path):
    env = recursive_crowd_env.parallel_env(scenario="six_agents", render_mode="rgb_array",
                                           render_size=200)
    env.reset(seed=0)
    frames = []
    for _ in range(20):
        env.step(still(env))
        frame = env.render()
        assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8
        frames.append(frame)
    assert len(np.unique(frames[-1].reshape(-1, 3), axis=0)) > 3  # walkers drawn in colour
    from recursive_crowd_env.rendering import save_frames, save_paths_png

    gif = save_frames(frames, tmp_path / "ep.gif", fps=10)
    assert gif.stat().st_size > 0
    png = save_paths_png(tmp_path / "paths.png", np.zeros((5, 2, 2)) + np.arange(5)[:, None, None],
                         goals=np.zeros((2, 2)), predicted=[(1, np.ones((4, 2)))],
                         collisions=[(0.0, 0.0)])
    assert png.read_bytes()[:4] == b"\x89PNG"
    env.close()
