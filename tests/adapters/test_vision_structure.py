"""The structure rules of the learned segmenter: part vocabulary and front/back orientation.

Checked against the simulator's own cars, trucks and houses, against hand-built probability
maps whose right answer is known by construction, and against a brute-force enumeration of
the orientation hypotheses.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("torch", reason="needs the vision extra: pip install 'lsg-db[vision]'")
pytest.importorskip("cv2", reason="needs the vision extra: pip install 'lsg-db[vision]'")

import sim
from adapters.vision import SIM_CLASSES, LearnedSegmenter, train
from adapters.vision._classes import (
    FRONT_BACK_PAIRS,
    PAIR_SPLIT_M,
    TARGET_LENGTH_M,
    TARGET_PARTS,
)
from adapters.vision._structure import Blob, choose_front, structured_parts, vehicle_majority
from lsg_db import ValidationError

CS = SIM_CLASSES
RNG = np.random.default_rng(5)


def _spec(cls: sim.TargetClass, seed: int) -> sim.TargetSpec:
    return sim.make_target(cls, "t", np.random.default_rng(seed), (0.0, 0.0, 0.0), 0.0)


def _centre(spec: sim.TargetSpec, part_cls: str) -> np.ndarray:
    pos = [s.position for p in spec.parts if p.cls.value == part_cls for s in p.solids]
    return np.mean(np.array(pos, dtype=np.float64), axis=0)


# ------------------------------------------------------------------ tables vs the simulator
@pytest.mark.parametrize("cls", list(sim.TargetClass))
def test_target_parts_are_the_simulators(cls: sim.TargetClass) -> None:
    for seed in range(3):
        assert {p.cls.value for p in _spec(cls, seed).parts} == TARGET_PARTS[cls.value]


@pytest.mark.parametrize("cls", [sim.TargetClass.CAR, sim.TargetClass.TRUCK])
def test_lengths_and_pairs_fit_the_simulators_vehicles(cls: sim.TargetClass) -> None:
    specs = [_spec(cls, seed) for seed in range(40)]
    lengths = [s.length for s in specs]
    assert min(lengths) <= TARGET_LENGTH_M[cls.value] <= max(lengths)
    assert abs(np.mean(lengths) - TARGET_LENGTH_M[cls.value]) < 0.15
    splits = PAIR_SPLIT_M[cls.value]
    for front, back in FRONT_BACK_PAIRS:
        if front not in TARGET_PARTS[cls.value] or back not in TARGET_PARTS[cls.value]:
            assert front not in splits
            continue
        f = np.array([_centre(s, front) for s in specs])
        b = np.array([_centre(s, back) for s in specs])
        split = (f[:, 0] + b[:, 0]) / 2.0
        assert abs(splits[front] - float(np.mean(split))) < 0.06, front
        assert (f[:, 0] > split).all() and (b[:, 0] < split).all(), front  # front ahead
        if abs(f[0, 1]) > 0.1:  # doors: a half-turn also swaps left and right
            assert (np.sign(f[:, 1]) == -np.sign(b[:, 1])).all(), (front, back)


# ------------------------------------------------------------------ brute-force orientation
def _brute_force(blobs: list[Blob], axis: np.ndarray, lo: float, hi: float,
                 length: float) -> list[bool]:
    """Every front direction along ``axis`` and both ends in view, scored one by one."""
    best: list[bool] = []
    best_score = -float("inf")
    for sign, end in itertools.product((1.0, -1.0), ("front", "back")):
        u = (sign * axis[0], sign * axis[1])
        far = hi if sign > 0 else -lo  # farthest and nearest point along u
        near = lo if sign > 0 else -hi
        centre = far - length / 2.0 if end == "front" else near + length / 2.0
        labels = [b.centroid[0] * u[0] + b.centroid[1] * u[1] > centre for b in blobs]
        score = sum(b.evidence if f else -b.evidence for b, f in zip(blobs, labels, strict=True))
        if score > best_score:
            best, best_score = labels, score
    return best


def test_choose_front_is_the_best_of_the_enumerated_hypotheses() -> None:
    axis = np.array([1.0, 0.0])
    for trial in range(200):
        n = int(RNG.integers(1, 8))
        blobs = [Blob((float(RNG.uniform(-2.5, 2.5)), float(RNG.uniform(-0.9, 0.9))),
                      float(RNG.normal())) for _ in range(n)]
        lo, hi = float(RNG.uniform(-2.5, -0.5)), float(RNG.uniform(0.5, 2.5))
        hyps = []
        for sign in (1.0, -1.0):
            u = sign * axis
            far, near = (hi, lo) if sign > 0 else (-lo, -hi)
            hyps += [(u, far - 2.2), (u, near + 2.2)]
        got = choose_front(blobs, hyps)
        want = _brute_force(blobs, axis, lo, hi, 4.4)
        score = sum(b.evidence if f else -b.evidence for b, f in zip(blobs, got, strict=True))
        best = sum(b.evidence if f else -b.evidence for b, f in zip(blobs, want, strict=True))
        assert score == pytest.approx(best), trial
    with pytest.raises(ValidationError, match="hypothesis"):
        choose_front([Blob((0.0, 0.0), 1.0)], [])


# ------------------------------------------------------------------ hand-built maps
H, W = 30, 120
M_PER_COL = 4.4 / W


def _side_view() -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, tuple[slice, slice]]]:
    """A car seen from its left side, front at the right (+x), as a model might see it.

    Returns probabilities, target labels, world points and where each region is. The
    model says "hood" at both ends, and has the doors the wrong way round; the head lights
    at the right end are sure. Truth: hood right, trunk left, front-left door right of the
    middle, rear-left door left of it.
    """
    p = np.full((CS.n_part_labels - 1, H, W), 0.01, dtype=np.float32)
    regions = {
        "rear-end": (slice(5, 25), slice(2, 22)),
        "front-end": (slice(5, 25), slice(95, 114)),
        "headlight": (slice(12, 18), slice(115, 119)),
        "front-door": (slice(5, 25), slice(62, 92)),
        "rear-door": (slice(5, 25), slice(26, 58)),
    }

    def put(region: str, probs: dict[str, float]) -> None:
        r, c = regions[region]
        for name, v in probs.items():
            p[CS.part_label(name) - 1, r, c] = v

    p[CS.part_label("body") - 1] = 0.6
    put("rear-end", {"hood": 0.55, "trunk": 0.40, "body": 0.01})
    put("front-end", {"hood": 0.60, "trunk": 0.35, "body": 0.01})
    put("headlight", {"headlight": 0.97, "body": 0.01})
    put("front-door", {"rear-right-door": 0.55, "front-left-door": 0.40, "body": 0.01})
    put("rear-door", {"front-right-door": 0.56, "rear-left-door": 0.39, "body": 0.01})
    p /= p.sum(0, keepdims=True)
    target = np.full((H, W), CS.target_label("car"), dtype=np.uint8)
    cols, rows = np.meshgrid(np.arange(W), np.arange(H))
    points = np.stack([(cols - W / 2) * M_PER_COL, 0.9 + 0.0 * rows, 1.5 - rows * 0.04],
                      axis=2).astype(np.float64)
    points[..., 1] += rows * 0.002  # the side is not a perfect line
    return p, target, points, regions


def _label(part: np.ndarray, region: tuple[slice, slice]) -> str:
    values, counts = np.unique(part[region], return_counts=True)
    return CS.parts[int(values[np.argmax(counts)]) - 1]


def test_a_car_seen_the_wrong_way_round_is_turned_by_its_lights() -> None:
    p, target, points, regions = _side_view()
    plain, _ = structured_parts(p, target, points, CS, orient=False)
    assert _label(plain, regions["rear-end"]) == "hood"  # what the network alone says
    assert _label(plain, regions["front-door"]) == "rear-right-door"
    part, conf = structured_parts(p, target, points, CS)
    assert _label(part, regions["front-end"]) == "hood"
    assert _label(part, regions["rear-end"]) == "trunk"
    assert _label(part, regions["headlight"]) == "headlight"
    assert _label(part, regions["front-door"]) == "front-left-door"
    assert _label(part, regions["rear-door"]) == "rear-left-door"
    r, c = regions["rear-end"]
    np.testing.assert_allclose(conf[r, c], p[CS.part_label("trunk") - 1, r, c], rtol=1e-6)


def test_the_same_car_turned_round_follows_its_tail_lights() -> None:
    p, target, points, regions = _side_view()
    hl, tl = CS.part_label("headlight") - 1, CS.part_label("tail-light") - 1
    p[[hl, tl]] = p[[tl, hl]]  # the right end's lights are now tail lights
    part, _ = structured_parts(p, target, points, CS)
    assert _label(part, regions["front-end"]) == "trunk"
    assert _label(part, regions["rear-end"]) == "hood"
    assert _label(part, regions["front-door"]) == "rear-right-door"
    assert _label(part, regions["rear-door"]) == "front-right-door"


def test_without_depth_the_pixels_keep_the_networks_labels() -> None:
    p, target, points, regions = _side_view()
    part, _ = structured_parts(p, target, np.full_like(points, np.nan), CS)
    plain, _ = structured_parts(p, target, None, CS)
    assert _label(part, regions["rear-end"]) == _label(plain, regions["rear-end"]) == "hood"


def test_each_target_keeps_to_the_parts_of_its_class() -> None:
    p = np.full((CS.n_part_labels - 1, 10, 20), 0.01, dtype=np.float32)
    target = np.zeros((10, 20), dtype=np.uint8)
    target[:, :8] = CS.target_label("truck")
    target[2:4, 2:4] = CS.target_label("car")  # a few pixels of the truck read as a car
    target[:, 12:] = CS.target_label("house")
    p[CS.part_label("trunk") - 1, :, :8] = 0.5  # no truck has a trunk ...
    p[CS.part_label("tailgate") - 1, :, :8] = 0.3  # ... the tailgate is next best
    p[CS.part_label("rear-right-door") - 1, :, 12:] = 0.5  # no house has a car door
    p[CS.part_label("wall") - 1, :, 12:] = 0.2
    part, conf = structured_parts(p, target, None, CS)
    assert (part[:, :8] == CS.part_label("tailgate")).all()
    assert (part[:, 12:] == CS.part_label("wall")).all()
    assert (part[:, 8:12] == 0).all()
    np.testing.assert_allclose(conf[:, :8], 0.3)
    np.testing.assert_allclose(conf[:, 12:], 0.2)


def test_bad_shapes_and_options_are_clear() -> None:
    p, target, points, _ = _side_view()
    with pytest.raises(ValidationError, match="prob must be"):
        structured_parts(p[:5], target, points, CS)
    with pytest.raises(ValidationError, match="points must be"):
        structured_parts(p, target, points[:, :, :2], CS)
    with pytest.raises(ValidationError, match="structure"):
        LearnedSegmenter(structure="yes")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="mirror"):
        LearnedSegmenter(mirror=1)  # type: ignore[arg-type]


# ------------------------------------------------------------------ pair-weighted training
def _random_data() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    part = rng.integers(0, CS.n_part_labels, (4, 24, 32)).astype(np.uint8)
    return {"rgb": rng.integers(0, 255, (4, 24, 32, 3)).astype(np.uint8),
            "depth": rng.uniform(1, 9, (4, 24, 32)).astype(np.float32),
            "target": (part > 0).astype(np.uint8), "part": part}


def test_pair_weight_changes_training_and_bad_weights_are_refused() -> None:
    data = _random_data()
    runs = [train(data, epochs=1, batch=2, seed=3, threads=1, pair_weight=w)[1].losses
            for w in (1.0, 1.0, 4.0)]
    assert runs[0] == runs[1]  # seeded
    assert runs[2][0] != pytest.approx(runs[0][0])  # heavier pairs, another loss
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValidationError, match="pair_weight"):
            train(data, epochs=1, pair_weight=bad)


def test_one_vehicle_blob_is_one_vehicle_class() -> None:
    car, truck, house = (CS.target_label(c) for c in ("car", "truck", "house"))
    target = np.zeros((8, 30), dtype=np.uint8)
    target[:, 0:10] = truck
    target[2:5, 1:4] = car  # 9 of 80 pixels of the truck read as a car
    target[:, 14:20] = car  # a car on its own
    target[:, 20:30] = house  # touching a house, which stays a house
    got = vehicle_majority(target, CS)
    want = target.copy()
    want[:, 0:10] = truck
    np.testing.assert_array_equal(got, want)
    target[:, 12:14] = truck  # 16 truck pixels joined to the 48-pixel car: all car
    want[:, 12:20] = car
    np.testing.assert_array_equal(vehicle_majority(target, CS), want)
    assert house in got


# ------------------------------------------------------------------ class-weighted training
def _two_part_data() -> dict[str, np.ndarray]:
    """Frames whose pixels are background, car or tailgate only."""
    rng = np.random.default_rng(1)
    on = rng.random((4, 24, 32)) < 0.5
    part = np.where(on, CS.part_label("tailgate"), 0).astype(np.uint8)
    return {"rgb": rng.integers(0, 255, (4, 24, 32, 3)).astype(np.uint8),
            "depth": rng.uniform(1, 9, (4, 24, 32)).astype(np.float32),
            "target": np.where(on, CS.target_label("car"), 0).astype(np.uint8), "part": part}


def test_class_weight_reweights_only_the_named_class() -> None:
    data = _two_part_data()

    def losses(weights: dict[str, float] | None) -> list[float]:
        out: list[float] = train(data, epochs=1, batch=2, seed=5, threads=1,
                                 class_weight=weights)[1].losses
        return out

    base = losses(None)
    # A weighted mean over pixels does not change with the weight of a label no pixel has:
    # the same run, step for step (a factor on the wrong label would change it).
    assert losses({"hood": 5.0, "truck": 5.0}) == base
    assert losses({"tailgate": 5.0})[0] != pytest.approx(base[0])  # part head
    assert losses({"car": 5.0})[0] != pytest.approx(base[0])  # target head
    for bad in ({"bicycle": 2.0}, {"tailgate": 0.0}, {"tailgate": float("nan")},
                {"tailgate": -1.0}):
        with pytest.raises(ValidationError, match="class_weight"):
            train(data, epochs=1, class_weight=bad)
