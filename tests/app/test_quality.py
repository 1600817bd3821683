"""Quality metrics and outliers: a bad take stands out among good ones; good ones do not."""

from __future__ import annotations

import numpy as np

from app.demo_files import Demonstration
from app.quality import compute_quality, outlier_reasons


def shaky(take: Demonstration, seed: int = 0) -> Demonstration:
    """The same take with the sticks shaken every step (what a bad operator does)."""
    noise = np.random.default_rng(seed).normal(0.0, 0.3, take.acts.shape)
    return Demonstration(
        obs=take.obs,
        acts=np.clip(take.acts + noise, -1, 1),
        rews=take.rews,
        infos=take.infos,
        terminal=take.terminal,
        timestamps=take.timestamps,
        operator_input=take.operator_input,
        meta=take.meta,
    )


def test_quality_of_an_expert_take(expert_takes):
    take = expert_takes["full"][0]
    quality = compute_quality(take, "full")
    assert quality.length == len(take) and quality.success
    assert quality.duration_s == take.timestamps[-1]
    assert quality.final_area_error < 0.5 and quality.final_x_error < 10 and quality.final_y_error < 10
    assert quality.path_length_m > 2.0
    assert set(quality.jerk_per_action) == {"throttle", "steering", "pan", "tilt"}
    assert compute_quality(shaky(take), "full").jerk > 10 * quality.jerk


def test_a_shaky_take_is_flagged_among_good_ones(studio, add_demo, expert_takes):
    good = [add_demo("base", i) for i in range(6)]
    assert not any(studio.library.get(d.id).outlier for d in good)
    bad = studio.library.add(shaky(expert_takes["base"][0]), "base", start="P1")
    assert bad.outlier and bad.outlier_reasons == ["jerk"]
    assert not any(studio.library.get(d.id).outlier for d in good)
    # Trashing the bad take leaves nothing flagged; the flags follow the library.
    studio.library.trash(bad.id)
    assert not any(studio.library.get(d.id).outlier for d in good)


def test_outliers_need_a_crowd_and_respect_each_metrics_scale():
    assert outlier_reasons({"length": np.array([300, 310, 900])}) == {}  # too few to judge
    lengths = np.array([300, 305, 310, 295, 302, 900, np.nan])  # NaN: not known for that demo
    assert outlier_reasons({"length": lengths}) == {5: ["length"]}
    assert outlier_reasons({"length": np.array([300, 305, 310, 295, 302, 100])}) == {5: ["length"]}
    # A slightly better final framing than the rest is no outlier; a much worse one is.
    errors = np.array([2.0, 2.1, 1.9, 2.0, 2.05, 0.1])
    assert outlier_reasons({"final_x_error": errors}) == {}
    errors[-1] = 30.0
    assert outlier_reasons({"final_x_error": errors, "length": lengths[:6]}) == {
        5: ["final_x_error", "length"]
    }
