"""The calibrated confidence (issue 10): a monotone map from the detector's raw score to the
probability that the detection is right, fitted by ``loadcam.tools.calibrate_confidence``
on the tuning seeds. These tests check the generated tables, the map, the fitting maths and
that ``detect`` reports it; they do not refit (that renders thousands of scenes)."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest

from loadcam.benchmarks.accuracy import expected_calibration_error, reliability
from loadcam.config import DetectConfig
from loadcam.detect import Hint, detect
from loadcam.detect import confidence as conf
from loadcam.tools.calibrate_confidence import MIN_BLOCK, isotonic, table


@pytest.mark.parametrize("name", ["WHOLE", "CUT"])
def test_the_generated_tables_are_monotone_probabilities(name: str) -> None:
    points = getattr(conf, name)
    assert len(points) >= 2
    xs, ps = [x for x, _ in points], [p for _, p in points]
    assert xs == sorted(xs) and len(set(xs)) == len(xs)
    assert all(0.0 < p < 1.0 for p in ps), ps  # (right + 0.5) / (n + 1): never 0 or 1
    assert ps == sorted(ps)
    assert conf.FIT["renderer"] == "loadcam" and conf.FIT["detections"] > 0


@pytest.mark.parametrize("cut", [False, True])
def test_the_map_is_monotone_bounded_and_flat_beyond_the_table(cut: bool) -> None:
    scores = np.linspace(0.001, 1.0, 400)
    values = [conf.calibrated(float(s), cut) for s in scores]
    assert all(0.0 <= v <= 1.0 for v in values)
    assert all(b >= a for a, b in itertools.pairwise(values))
    points = conf.CUT if cut else conf.WHOLE
    assert conf.calibrated(points[0][0] / 2, cut) == pytest.approx(points[0][1])
    assert conf.calibrated(1.0, cut) == pytest.approx(points[-1][1])
    assert conf.calibrated(0.0, cut) == 0.0  # a miss


def test_interpolate_is_linear_between_points() -> None:
    points = ((0.2, 0.5), (0.6, 0.9))
    assert conf.interpolate(points, 0.4) == pytest.approx(0.7)
    assert conf.interpolate(points, 0.1) == 0.5 and conf.interpolate(points, 0.9) == 0.9


def test_isotonic_pools_violators_and_small_blocks() -> None:
    # low scores mostly wrong, high scores right, one wrong high score (a violator)
    scores = [0.1 * i / 60 for i in range(60)] + [0.5 + 0.5 * i / 120 for i in range(120)]
    right = [i % 3 == 0 for i in range(60)] + [i != 100 for i in range(120)]
    blocks = isotonic(scores, right)
    shares = [share for _, share, _ in blocks]
    assert shares == sorted(shares)
    assert all(n >= MIN_BLOCK for _, _, n in blocks)
    assert sum(n for _, _, n in blocks) == len(scores)
    assert shares[0] < 0.5 < shares[-1]
    points = table(blocks)
    assert [p for _, p in points] == sorted(p for _, p in points)
    assert all(0 < p < 1 for _, p in points)


def test_reliability_and_ece_of_a_perfectly_calibrated_set() -> None:
    rng = np.random.default_rng(1)
    c = rng.uniform(0.5, 1.0, 20000)
    answers = [(float(x), bool(rng.uniform() < x)) for x in c]
    assert expected_calibration_error(answers) < 0.02
    over = [(min(1.0, x + 0.2), ok) for x, ok in answers]  # over-confident by 0.2
    assert expected_calibration_error(over) > 0.1
    rows = reliability(answers)
    assert sum(r["n"] for r in rows) == len(answers)


def test_detect_reports_the_raw_score_and_its_calibrated_confidence() -> None:
    img = np.full((480, 640, 3), 150, np.uint8)
    cv2.circle(img, (300, 200), 27, (20, 20, 20), -1, cv2.LINE_AA)
    for hint in (Hint(None, 27.0), Hint((303.0, 198.0), 27.0)):
        r = detect(img, DetectConfig(), hint)
        assert r.found and 0.3 <= r.score <= 1.0 and not r.cut
        assert r.confidence == pytest.approx(conf.calibrated(r.score, False))
    # a load cut by the image edge reads the CUT table
    edge = np.full((480, 640, 3), 150, np.uint8)
    cv2.circle(edge, (12, 200), 27, (20, 20, 20), -1, cv2.LINE_AA)
    r = detect(edge, DetectConfig(), Hint(None, 27.0))
    assert r.found and r.cut
    assert r.confidence == pytest.approx(conf.calibrated(r.score, True))
    miss = detect(np.full((480, 640, 3), 150, np.uint8), DetectConfig(), Hint(None, 27.0))
    assert not miss.found and miss.confidence == 0.0 and miss.score == 0.0
