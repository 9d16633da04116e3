"""Co-location from mutual observation (mutualmocap.session.colocation)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mutualmocap.session.colocation import colocate, fit_yaw_translation

ASSETS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bodymodel" / "makehuman"


def yaw_translation(angle, t):
    c, s = math.cos(angle), math.sin(angle)
    m = np.eye(4)
    m[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    m[:3, 3] = t
    return m


def test_the_fit_recovers_a_heading_and_a_shift_exactly():
    rng = np.random.default_rng(1)
    truth = yaw_translation(2.5, [1.0, -0.2, 3.0])
    local = rng.uniform(-2, 2, (20, 3))
    session = local @ truth[:3, :3].T + truth[:3, 3]
    assert np.allclose(fit_yaw_translation(local, session), truth, atol=1e-9)


def test_wrong_pairs_are_left_out():
    # two heads moving a little, 30 % of the pairs wrong by a metre or more (furniture taken
    # for a person): the fit keeps the right ones and lands within a centimetre
    rng = np.random.default_rng(2)
    truth = yaw_translation(-1.0, [0.5, 0.0, -2.0])
    heads = np.array([[0.0, 1.6, 0.0], [0.2, 1.7, 2.0]])
    local = heads[rng.integers(0, 2, 300)] + rng.normal(scale=0.1, size=(300, 3))
    session = local @ truth[:3, :3].T + truth[:3, 3] + rng.normal(scale=0.02, size=(300, 3))
    wrong = rng.random(300) < 0.3
    session[wrong] += rng.uniform(1.0, 2.0, (int(wrong.sum()), 3))
    transform, fit = colocate(local, session)
    assert fit["pairs"] == 300 and abs(fit["kept"] - int((~wrong).sum())) <= 10
    points = heads @ transform[:3, :3].T + transform[:3, 3]
    assert np.abs(points - (heads @ truth[:3, :3].T + truth[:3, 3])).max() < 0.01


def test_bad_points_are_named():
    with pytest.raises(ValueError, match=r"points: expected two \(N, 3\) arrays"):
        fit_yaw_translation(np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="points: expected finite"):
        fit_yaw_translation(np.full((3, 3), np.nan), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="horizontal spread"):
        fit_yaw_translation(np.array([[0, 0, 0], [0, 1, 0.0]]), np.array([[0, 0, 0], [0, 1, 0.0]]))
    with pytest.raises(ValueError, match=r"points: expected two \(N, 3\) arrays"):
        colocate(np.zeros((4, 2)), np.zeros((4, 2)))


@pytest.mark.skipif(not ASSETS.is_dir(), reason=f"MakeHuman assets not found at {ASSETS} (shared data absent)")
def test_two_headsets_find_each_others_space_face_to_face():
    # 10 s face to face, headset 2 in a space turned 70 degrees and shifted 2.5 m, through the
    # hub's live co-location: placed after 5 s; the 1 degree and 3 cm (docs/fusion.md)
    from mutualmocap.session.evaluation import evaluate_colocation

    result = evaluate_colocation(seed=1, seconds=10.0, frame_rate_hz=15.0, body_assets=ASSETS)
    assert result["placed_after_s"] is not None and result["placed_after_s"] <= 6.0, result
    assert result["yaw_error_deg"] <= 1.0, result
    assert result["position_error_m"] <= 0.03, result
