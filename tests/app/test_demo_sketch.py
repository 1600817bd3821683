"""The Library's demo detail draws the subject where it stood (GET /api/demos/{id}'s
series: `subject_x`, `subject_y`): a follow's walking subject, not the origin."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.library.demo_files import Demonstration
from tests.app.conftest import record_expert


@pytest.fixture(scope="module")
def follow_take() -> Demonstration:
    """A short follow: the subject walks while the expert keeps it framed."""
    return record_expert("base", seed=0, max_steps=60, shot="follow")


def test_a_follow_s_series_has_the_subject_s_walk(client, studio, follow_take):
    demo = studio.library.add(follow_take, "base", start="P3", shot="follow")
    series = client.get(f"/api/demos/{demo.id}").json()["series"]
    walk = [(info["subject"]["x"], info["subject"]["y"]) for info in follow_take.infos]
    assert len(series["subject_x"]) == len(series["step"]) == len(walk)
    assert series["subject_x"] == pytest.approx([x for x, _ in walk])
    assert series["subject_y"] == pytest.approx([y for _, y in walk])
    assert np.hypot(walk[-1][0] - walk[0][0], walk[-1][1] - walk[0][1]) > 0.05  # it walked


def test_a_demo_from_before_the_subject_moved_says_nothing_of_it(client, studio, follow_take):
    infos = [{key: value for key, value in info.items() if key != "subject"} for info in follow_take.infos]
    older = dataclasses.replace(follow_take, infos=infos)
    demo = studio.library.add(older, "base", start="P3")
    series = client.get(f"/api/demos/{demo.id}").json()["series"]
    assert set(series["subject_x"]) == set(series["subject_y"]) == {None}  # the UI draws it at the origin
