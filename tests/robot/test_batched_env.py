"""The batched dolly-in env is N single envs: same seeds and actions, same observations,
rewards, ends and infos, through the whole VecEnv API that SB3 and imitation use.

Tolerance (docs/task.md, "The batched env"): observations (float32) and rewards to
1e-6, the framing, the pose and the reward terms in the infos to 1e-9. The batch does
the single env's arithmetic in a compiled loop, so the two differ at most in the last
bits of a sum (in practice they have agreed exactly).
"""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from robot.camera import PinholeCamera, turret_camera_pose
from robot.config import SubjectBox, SubjectConfig, TaskConfig
from robot.envs import batch_kernel as kernel
from robot.envs.batch import DollyInBatch
from robot.envs.dolly_in import DollyInEnv
from robot.envs.vec_env import BatchedDollyInVecEnv
from robot.expert import ScriptedExpert
from robot.framing_sensors import AnalyticFraming
from robot.starts import START_SPECS

TASKS = ("base", "full")
OBS_ATOL = 1e-6
INFO_ATOL = 1e-9
MAX_STEPS = 600
"""Episodes of at most 20 s (timeouts: `test_timeouts_are_truncations_with_the_final_observation`)."""
STEPS_AFTER_THE_ENDS = 30
"""The side-by-side run goes on this long once every env has ended an episode (a shot or a
failure) and one env a second (~340 to ~600 steps from the start specs), so that the envs'
next episodes run too. Every reward term is compared on every step, so a wrong one shows
on the first; a wrong end, reset or terminal observation where the first episodes end."""
INFO_GROUPS = ("framing", "robot", "turret", "reward_terms")


def assert_close(actual, expected, atol: float, err_msg: str = "") -> None:
    """`np.testing.assert_allclose`, its message included, at an eighth of its cost when the
    two agree (as they do on each of the many thousand values a side-by-side run compares)."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    if actual.shape != expected.shape or not np.all(np.abs(actual - expected) <= atol + 1e-7 * np.abs(expected)):
        np.testing.assert_allclose(actual, expected, atol=atol, err_msg=err_msg)


def reference(n: int, task: str, start: str, info: str = "full") -> DummyVecEnv:
    return DummyVecEnv([lambda: DollyInEnv(task=task, start=start, info=info, max_steps=MAX_STEPS) for _ in range(n)])


def actions_for(obs: np.ndarray, expert: ScriptedExpert, state, starts: np.ndarray, rng: np.random.Generator):
    """Half the envs follow the expert (shots that complete), half drive at random
    (subjects lost, robots too close or out of the arena)."""
    expert_actions, state = expert(obs, state, starts)
    random_actions = rng.uniform(-1, 1, size=expert_actions.shape).astype(np.float32)
    random_actions[:, 0] = np.abs(random_actions[:, 0])  # forward, so that failures come soon
    half = obs.shape[0] // 2
    return np.concatenate((expert_actions[:half], random_actions[half:])), state


def assert_infos_match(expected: dict, actual: dict) -> None:
    assert actual.keys() == expected.keys()
    for key in ("outcome", "is_success", "start", "step", "TimeLimit.truncated"):
        assert actual.get(key) == expected.get(key), key
    for group in INFO_GROUPS:
        assert actual[group].keys() == expected[group].keys()
    assert actual["framing"]["visible"] == expected["framing"]["visible"]
    names = [(group, name) for group in INFO_GROUPS for name in expected[group]]
    assert_close(
        [float(actual[group][name]) for group, name in names],
        [float(expected[group][name]) for group, name in names],
        atol=INFO_ATOL,
        err_msg=str(names),
    )
    if "terminal_observation" in expected:
        assert_close(actual["terminal_observation"], expected["terminal_observation"], atol=OBS_ATOL)


def run_side_by_side(task: str, start: str, n: int = 6, steps: int = 900, seed: int = 11):
    """Step `n` single envs and the batch together with the same actions, comparing all
    they return, until every env has ended an episode, one env two, and
    `STEPS_AFTER_THE_ENDS` more steps have run (at most `steps`). The (step, env, outcome)
    of every end."""
    single, batched = (
        reference(n, task, start),
        BatchedDollyInVecEnv(n, task=task, start=start, info="full", max_steps=MAX_STEPS),
    )
    single.seed(seed)
    batched.seed(seed)
    obs_single, obs_batched = single.reset(), batched.reset()
    np.testing.assert_allclose(obs_batched, obs_single, atol=OBS_ATOL)
    for expected, actual in zip(single.reset_infos, batched.reset_infos, strict=True):
        assert_infos_match(expected, actual)
    expert, rng, state = ScriptedExpert(task, "none"), np.random.default_rng(seed), None
    starts = np.ones(n, dtype=bool)
    ends: list[tuple[int, int, str]] = []
    last_step = steps - 1
    for step in range(steps):
        actions, state = actions_for(obs_single, expert, state, starts, rng)
        obs_single, rewards_single, dones_single, infos_single = single.step(actions)
        obs_batched, rewards_batched, dones_batched, infos_batched = batched.step(actions)
        assert_close(obs_batched, obs_single, atol=OBS_ATOL)
        assert_close(rewards_batched, rewards_single, atol=OBS_ATOL)
        np.testing.assert_array_equal(dones_batched, dones_single)
        for expected, actual in zip(infos_single, infos_batched, strict=True):
            assert_infos_match(expected, actual)
        ends += [(step, index, infos_single[index]["outcome"]) for index in np.flatnonzero(dones_single)]
        starts = dones_single  # the expert forgets the finished episodes
        episodes = np.bincount([index for _, index, _ in ends], minlength=n)
        if last_step == steps - 1 and episodes.min() >= 1 and episodes.max() >= 2:
            last_step = min(last_step, step + STEPS_AFTER_THE_ENDS)
        if step == last_step:
            break
    single.close()
    batched.close()
    return ends


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("start", START_SPECS)
def test_the_batch_and_single_envs_agree_step_by_step_for_every_start(task, start):
    ends = run_side_by_side(task, start)
    outcomes = {outcome for _, _, outcome in ends}
    assert "success" in outcomes, outcomes
    assert outcomes & {"subject_lost", "too_close", "left_arena"}, outcomes
    # Episodes ended at different steps in different envs, and every env was reset and
    # carried on (some envs ended several episodes).
    assert len({step for step, _, _ in ends}) > 3
    assert {index for _, index, _ in ends} == set(range(6))
    assert len(ends) > 6


@pytest.mark.parametrize("task", TASKS)
def test_timeouts_are_truncations_with_the_final_observation(task):
    n = 4
    single = DummyVecEnv([lambda: DollyInEnv(task=task, start="centre", max_steps=30) for _ in range(n)])
    batched = BatchedDollyInVecEnv(n, task=task, start="centre", max_steps=30, info="full")
    single.seed(3)
    batched.seed(3)
    single.reset()
    batched.reset()
    still = np.zeros((n, 2 if task == "base" else 4), dtype=np.float32)
    for _ in range(29):
        _, _, dones, _ = batched.step(still)
        single.step(still)
        assert not dones.any()
    obs_single, _, dones_single, infos_single = single.step(still)
    obs, _, dones, infos = batched.step(still)
    assert dones.all() and dones_single.all()
    for expected, actual in zip(infos_single, infos, strict=True):
        assert actual["outcome"] == "timeout" and actual["TimeLimit.truncated"] is True
        assert_infos_match(expected, actual)
    # The returned observations already start the next episodes.
    np.testing.assert_allclose(obs, obs_single, atol=OBS_ATOL)
    assert [info["step"] for info in batched.reset_infos] == [0] * n


def test_minimal_infos_carry_what_the_learners_read():
    venv = BatchedDollyInVecEnv(3, task="base", max_steps=5)
    venv.reset()
    for _ in range(5):
        _, _, dones, infos = venv.step(np.zeros((3, 2), dtype=np.float32))
    assert dones.all()
    for info in infos:
        assert set(info) == {"outcome", "is_success", "TimeLimit.truncated", "terminal_observation"}
        assert info["outcome"] == "timeout" and info["is_success"] is False


def test_seeds_give_the_single_envs_starts_and_unseeded_envs_differ():
    venv = BatchedDollyInVecEnv(4, task="full", start="random")
    assert venv.seed(100) == [100, 101, 102, 103]
    first = venv.reset()
    for index in range(4):
        env = DollyInEnv(task="full", start="random")
        obs, _ = env.reset(seed=100 + index)
        np.testing.assert_array_equal(first[index], obs)
        assert venv.get_attr("start_pose", indices=index)[0] == env.start_pose
    venv.seed(100)
    np.testing.assert_array_equal(venv.reset(), first)
    assert not np.array_equal(venv.reset()[0], first[0])  # no seed: the generators go on


def test_get_attr_set_attr_env_method_and_options_reach_one_env():
    venv = BatchedDollyInVecEnv(3, task="base", start="random", info="full")
    venv.seed(0)
    venv.reset()
    assert venv.get_attr("task") == ["base"] * 3
    assert venv.get_attr("render_mode") == [None] * 3
    venv.set_attr("start_spec", "left", indices=[1])
    assert venv.get_attr("start_spec") == ["random", "left", "random"]
    obs, info = venv.env_method("reset", seed=5, indices=1)[0]
    assert info["start"] == "P1"
    single = DollyInEnv(task="base", start="left")
    expected, _ = single.reset(seed=5)
    np.testing.assert_array_equal(obs, expected)
    np.testing.assert_array_equal(venv.step(np.zeros((3, 2), dtype=np.float32))[0][1], single.step(np.zeros(2))[0])
    venv.set_options({"start": "right"})
    venv.reset()
    assert [info["start"] for info in venv.reset_infos] == ["P5"] * 3
    venv.reset()  # options hold for one reset only
    assert [info["start"] for info in venv.reset_infos] == ["random", "P1", "random"]
    with pytest.raises(ValueError, match="unknown start"):
        venv.set_attr("start_spec", "P9")
    with pytest.raises(AttributeError):
        venv.set_attr("max_steps", 3)
    assert venv.env_is_wrapped(VecMonitor) == [False] * 3


@pytest.mark.parametrize(
    "bad",
    [np.full((3, 2), np.nan), np.array([[0.0, 0.0], [0.0, np.inf], [0.0, 0.0]]), np.zeros((3, 4)), np.zeros(2), "x"],
)
def test_bad_actions_are_refused_and_change_nothing(bad):
    venv = BatchedDollyInVecEnv(3, task="base")
    venv.seed(1)
    venv.reset()
    before = venv.batch.state.copy(), venv.batch.counters.copy()
    with pytest.raises(ValueError, match=r"NaN or infinite|shape|numbers"):
        venv.step(bad)
    np.testing.assert_array_equal(venv.batch.state, before[0])
    np.testing.assert_array_equal(venv.batch.counters, before[1])


def test_out_of_range_actions_are_clipped_as_the_single_env_clips_them():
    batch, env = DollyInBatch(1, task="full"), DollyInEnv(task="full")
    batch.reset_one(0, seed=2)
    env.reset(seed=2)
    wild = np.array([[5.0, -3.0, 2.0, -9.0]])
    np.testing.assert_array_equal(batch.step(wild).observations[0], env.step(wild[0])[0])


def test_the_vec_env_works_under_sb3s_monitor_and_learner():
    from stable_baselines3 import PPO

    venv = VecMonitor(BatchedDollyInVecEnv(4, task="base", max_steps=50), info_keywords=("is_success",))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(512)
    episodes = list(model.ep_info_buffer)
    assert episodes and all(episode["l"] <= 50 for episode in episodes)
    assert all("is_success" in episode for episode in episodes)


WALL = SubjectConfig(boxes=(SubjectBox((0.0, 0.0, 0.5), (3.0, 0.05, 0.5)),))
"""A 6 m wide wall: close to it, parts of it are behind the camera while others are in view."""


@pytest.mark.parametrize("subject", ("figure", "wall"))
def test_framing_is_the_analytic_sensors_where_the_subject_is_cut_behind_or_around_the_frame(subject):
    """Poses close to the subject, looking anywhere: the subject cut by the frame's edges,
    partly behind the camera, or covering the frame's corners, each clipped exactly."""
    config, n = TaskConfig(subject=SubjectConfig() if subject == "figure" else WALL), 4000
    rng = np.random.default_rng(7)
    batch = DollyInBatch(n, task="full", config=config)
    for index in range(n):
        batch.reset_one(index, seed=index)
    if subject == "figure":
        distance, bearing = rng.uniform(0.55, 4.0, n), rng.uniform(-np.pi, np.pi, n)
        x, y = distance * np.sin(bearing), -distance * np.cos(bearing)
        yaw = np.arctan2(-y, -x) + rng.uniform(-1.2, 1.2, n)
    else:
        x, y, yaw = rng.uniform(-2.5, 2.5, n), -rng.uniform(0.2, 2.0, n), rng.uniform(-np.pi, np.pi, n)
    batch.state[:, [kernel.X, kernel.Y, kernel.YAW]] = np.stack((x, y, yaw), axis=1)
    batch.state[:, kernel.PAN] = rng.uniform(-1.5, 1.5, n)
    batch.state[:, kernel.TILT] = rng.uniform(-0.5, 0.5, n)
    batch.state[:, [kernel.SPEED, kernel.YAW_RATE, kernel.PAN_RATE, kernel.TILT_RATE]] = 0.0
    batch.step(np.zeros((n, 4)))  # at rest under zero commands: the robots stay where they were put

    camera = PinholeCamera(config.camera)
    sensor = AnalyticFraming(camera, config.subject)
    cases = dict.fromkeys(("in frame", "cut by the frame", "covers a corner", "partly behind", "unseen"), 0)
    for index in range(n):
        x, y, yaw, pan, tilt = batch.state[index, [kernel.X, kernel.Y, kernel.YAW, kernel.PAN, kernel.TILT]].tolist()
        pose = turret_camera_pose(x, y, yaw, pan, tilt, config.robot)
        expected, actual = sensor.measure(pose, None, None), batch.framing(index)
        assert actual.visible == expected.visible, index
        np.testing.assert_allclose(actual[1:], expected[1:], atol=INFO_ATOL, err_msg=str(index))
        forward = camera.to_camera(sensor.corners, pose)[:, 0]
        edges = (expected.x_min == 0.0) + (expected.y_min == 0.0) + (expected.x_max == 120.0) + (expected.y_max == 80.0)
        if not expected.visible:
            cases["unseen"] += 1
        elif forward.min() <= sensor.near:
            cases["partly behind"] += 1
        elif edges >= 2:
            cases["covers a corner"] += 1
        elif edges == 1:
            cases["cut by the frame"] += 1
        else:
            cases["in frame"] += 1
    wanted = ("partly behind",) if subject == "wall" else ("in frame", "cut by the frame", "covers a corner", "unseen")
    assert min(cases[name] for name in wanted) >= 20, cases


def test_a_piece_covering_the_frame_is_the_whole_frame():
    """The frame's corners inside the subject's hull bound the piece (nothing else does
    when the hull's edges all pass outside the frame)."""
    box = np.empty(4)
    xs, ys = np.array([-50.0, 170.0, 60.0]), np.array([-10.0, -10.0, 400.0])
    assert kernel._piece_box(xs, ys, 3, box)
    np.testing.assert_allclose(box, (0.0, 0.0, 120.0, 80.0))
    xs, ys = np.array([-10.0, 30.0, -10.0]), np.array([-10.0, -10.0, 30.0])  # around the top-left corner
    assert kernel._piece_box(xs, ys, 3, box)
    np.testing.assert_allclose(box, (0.0, 0.0, 20.0, 20.0))
    xs, ys = np.array([130.0, 150.0, 140.0]), np.array([10.0, 10.0, 30.0])  # beside the frame
    assert not kernel._piece_box(xs, ys, 3, box)
