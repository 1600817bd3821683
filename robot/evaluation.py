"""Running episodes and scoring them the paper's way (DESIGN.md, "Evaluation").

Per episode: cumulative handcrafted reward, final area, x and y and their absolute
errors from the targets, success and outcome, length, and jerk. `summarize` gives
the means (and standard deviations) that `dolly sim` prints and that the worker's
evaluations store.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from robot.config import FramingTargets
from robot.envs.dolly_in import DollyInEnv
from robot.metrics import mean_squared_jerk

PolicyCallable = Callable[[np.ndarray, Any, Any], tuple[np.ndarray, Any]]
"""imitation's policy callable: (observations, state, episode_starts) -> (actions, state)."""


@dataclass
class EpisodeResult:
    """One episode, scored."""

    start: str
    outcome: str
    success: bool
    episode_return: float
    length: int
    final_area: float
    final_x: float
    final_y: float
    area_error: float
    x_error: float
    y_error: float
    jerk: float
    """Mean squared jerk of the normalised actions (per second cubed), averaged over action fields."""
    reward_terms: dict[str, float] = field(default_factory=dict)
    """Each reward term summed over the episode."""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class EpisodeTrace:
    """Per-step series of an episode, for videos, plots and sim-to-real comparisons."""

    observations: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)


def score_episode(
    start: str,
    actions: np.ndarray,
    rewards: Sequence[float],
    infos: Sequence[dict[str, Any]],
    targets: FramingTargets,
    dt_s: float,
    truncated: bool,
) -> EpisodeResult:
    """Score one finished episode from its actions, rewards and infos."""
    last = infos[-1]
    framing = last["framing"]
    # The final framing is the last one in which the subject was seen.
    for info in reversed(infos):
        if info["framing"]["visible"]:
            framing = info["framing"]
            break
    outcome = last.get("outcome") or ("timeout" if truncated else "unfinished")
    terms: dict[str, float] = {}
    for info in infos[1:]:
        for name, value in info["reward_terms"].items():
            terms[name] = terms.get(name, 0.0) + value
    return EpisodeResult(
        start=start,
        outcome=outcome,
        success=outcome == "success",
        episode_return=float(np.sum(rewards)),
        length=len(rewards),
        final_area=float(framing["area"]),
        final_x=float(framing["x"]),
        final_y=float(framing["y"]),
        area_error=abs(float(framing["area"]) - targets.area_pct),
        x_error=abs(float(framing["x"]) - targets.x),
        y_error=abs(float(framing["y"]) - targets.y),
        jerk=mean_squared_jerk(actions, dt_s),
        reward_terms=terms,
    )


def run_episode(
    env: DollyInEnv,
    policy: PolicyCallable,
    seed: int | None = None,
    start: str | None = None,
    record_frames: bool = False,
    frame_width_px: int | None = None,
) -> tuple[EpisodeResult, EpisodeTrace]:
    """Run one episode of `policy` on the (unwrapped) env and score it."""
    options = {"start": start} if start else None
    obs, info = env.reset(seed=seed, options=options)
    trace = EpisodeTrace(observations=[obs], infos=[info])
    width = frame_width_px or env.config.camera.render_width_px
    if record_frames:
        trace.frames.append(env.render_camera(width))
    state: Any = None
    episode_start = np.ones(1, dtype=bool)
    truncated = False
    while True:
        actions, state = policy(obs[None, :], state, episode_start)
        episode_start = np.zeros(1, dtype=bool)
        action = np.asarray(actions, dtype=np.float32).reshape(-1)
        obs, reward, terminated, truncated, info = env.step(action)
        trace.observations.append(obs)
        trace.actions.append(action)
        trace.rewards.append(reward)
        trace.infos.append(info)
        if record_frames:
            trace.frames.append(env.render_camera(width))
        if terminated or truncated:
            break
    assert env.start_pose is not None
    result = score_episode(
        env.start_pose.name,
        np.array(trace.actions),
        trace.rewards,
        trace.infos,
        env.config.targets,
        env.config.control_dt_s,
        truncated,
    )
    return result, trace


def summarize(results: Iterable[EpisodeResult]) -> dict[str, Any]:
    """Means and standard deviations over episodes, as `dolly sim --json` prints them."""
    results = list(results)
    if not results:
        raise ValueError("no episodes to summarize")

    def stats(name: str) -> tuple[float, float]:
        values = np.array([getattr(r, name) for r in results], dtype=float)
        return float(values.mean()), float(values.std())

    mean_return, std_return = stats("episode_return")
    outcomes: dict[str, int] = {}
    for r in results:
        outcomes[r.outcome] = outcomes.get(r.outcome, 0) + 1
    summary: dict[str, Any] = {
        "episodes": len(results),
        "success_rate": float(np.mean([r.success for r in results])),
        "mean_return": mean_return,
        "std_return": std_return,
    }
    for name in ("final_area", "final_x", "final_y"):
        summary[f"mean_{name}"] = stats(name)[0]
    for metric in ("area", "x", "y"):
        mean, std = stats(f"{metric}_error")
        summary[f"mean_final_{metric}_error"] = mean
        summary[f"std_final_{metric}_error"] = std
    summary["mean_length"] = stats("length")[0]
    summary["mean_jerk"] = stats("jerk")[0]
    summary["outcomes"] = outcomes
    return summary
