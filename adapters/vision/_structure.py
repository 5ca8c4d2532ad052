"""Structure imposed on a segmenter's part probabilities: what a target is built of, and
which end of a vehicle is its front.

Two rules, both using only the frame (its depth, intrinsics and pose) and the network's
probabilities:

1. Part vocabulary. Every connected component of target pixels takes the majority target
   class of its pixels, and its part labels are chosen among the parts that class has
   (:data:`TARGET_PARTS`: no trunk on a truck, no door leaf on a house wall ...).
2. Front and back. A network that mistakes a car's front for its back labels the hood as
   the trunk, the front-left door as the rear-right door, and so on
   (:data:`FRONT_BACK_PAIRS`). Per vehicle instance, each pair's two members are merged
   into one class; every connected blob of a merged class is one decision, front or back.
   The decisions of an instance are taken together: the instance's visible points (world
   frame, on the ground plane) give its long axis (minimum-area rectangle) and its extent
   along it; a hypothesis is a direction of the front along that axis and the end of the
   vehicle that is in view, which puts the vehicle's centre at ``end -/+ length / 2``;
   each blob is then front or back by which side of the centre its centroid lies (shifted
   by where its pair divides, :data:`PAIR_SPLIT_M`: a truck's doors sit ahead of its
   centre). The
   hypothesis with the largest evidence wins. A blob's evidence is
   ``sqrt(min(pixels, 200)) * (2 m - 1)`` with ``m`` its share of front probability;
   head and tail lights (told apart by colour) count three times, and blobs of the parts
   only a vehicle's back has (tailgate, bed) count as back evidence. Lights keep their own
   labels, and so do blobs of a pair whose other member the vehicle's class lacks (a
   truck's hood); the other pair blobs take the member of their side.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from lsg_db import ValidationError

from ._classes import PAIR_SPLIT_M, REAR_ONLY_PARTS, TARGET_LENGTH_M, TARGET_PARTS, ClassSet

__all__ = [
    "EVIDENCE_CAP_PX",
    "LIGHT_WEIGHT",
    "MIN_INSTANCE_POINTS",
    "Blob",
    "choose_front",
    "orientation_hypotheses",
    "structured_parts",
    "vehicle_majority",
    "vocabulary_table",
]

EVIDENCE_CAP_PX = 200
"""A blob's evidence grows with the square root of its pixels up to this many."""

LIGHT_WEIGHT = 3.0
"""Head and tail lights count this many times a blob of the same size."""

REAR_WEIGHT = 1.0
"""Weight of a tailgate or bed blob as evidence of the back."""

MIN_INSTANCE_POINTS = 30
"""Instances with fewer depth points than this keep the per-pixel labels."""

RADIUS_LENGTHS = 0.75
"""Points farther than this many vehicle lengths from the instance's median are dropped
(stray pixels at the silhouette whose depth is the background)."""


@dataclass(frozen=True)
class Blob:
    """One front-or-back decision: a connected blob of a merged pair class.

    Attributes
    ----------
    centroid
        Mean (x, y) world position of its pixels with depth.
    evidence
        Positive for the front, negative for the back.
    split
        Metres ahead of the vehicle's centre where its pair divides front from back.
    """

    centroid: tuple[float, float]
    evidence: float
    split: float = 0.0


def vocabulary_table(target: NDArray[np.uint8], classes: ClassSet) -> tuple[
        NDArray[np.bool_], NDArray[np.uint8]]:
    """The parts each target class has, and each pixel's component's majority class.

    Returns
    -------
    table
        ``n_target_labels x n_parts`` bool: row ``t`` says which part labels (``k + 1`` at
        index ``k``) target label ``t`` may take (all True for background and for classes
        without a vocabulary).
    instance_class
        HxW majority target label of the pixel's 8-connected target component (0 off
        targets).
    """
    n_parts = classes.n_part_labels - 1
    table = np.ones((classes.n_target_labels, n_parts), dtype=np.bool_)
    for t, name in enumerate(classes.targets, start=1):
        vocab = TARGET_PARTS.get(name)
        if vocab is not None:
            table[t] = [part in vocab for part in classes.parts]
    n, comp = cv2.connectedComponents((target > 0).astype(np.uint8), connectivity=8)
    nt = classes.n_target_labels
    counts = np.bincount(comp.ravel().astype(np.int64) * nt + target.ravel(),
                         minlength=max(n, 1) * nt).reshape(-1, nt)
    major = counts[:, 1:].argmax(1) + 1
    major[0] = 0
    inst_cls = major[comp].astype(np.uint8)
    return table, inst_cls


def vehicle_majority(target: NDArray[np.uint8], classes: ClassSet) -> NDArray[np.uint8]:
    """Target labels with every 8-connected blob of vehicle pixels (car or truck) given its
    majority vehicle class, so one vehicle is not split into a car and a truck."""
    vehicles = [classes.target_label(n) for n in TARGET_LENGTH_M if n in classes.targets]
    if len(vehicles) < 2:
        return target
    n, comp = cv2.connectedComponents(np.isin(target, vehicles).astype(np.uint8),
                                      connectivity=8)
    if n <= 1:
        return target
    counts = np.stack([np.bincount(comp[target == v], minlength=n) for v in vehicles], 1)
    major = np.asarray(vehicles, dtype=np.uint8)[counts.argmax(1)]
    return np.where(comp > 0, major[comp], target).astype(np.uint8)


def orientation_hypotheses(points: NDArray[np.float64], length: float) -> list[
        tuple[NDArray[np.float64], float]]:
    """The four (front direction ``u``, centre ``c``) hypotheses of an instance.

    ``points`` are its ground-plane points (N x 2). The long axis is the longer side of their
    minimum-area rectangle; ``u`` is either way along it, and the centre is ``length / 2``
    behind the farthest point along ``u`` (the front end in view) or ``length / 2`` ahead of
    the nearest (the back end in view), both taken at the 2nd/98th percentile.
    """
    (_, _), (_, _), angle = cv2.minAreaRect(points.astype(np.float32))
    t = np.deg2rad(angle)
    axes = [np.array([np.cos(t), np.sin(t)]), np.array([-np.sin(t), np.cos(t)])]
    extents = [float(np.ptp(points @ a)) for a in axes]
    axis = axes[int(np.argmax(extents))]
    out: list[tuple[NDArray[np.float64], float]] = []
    for sign in (1.0, -1.0):
        u = sign * axis
        proj = points @ u
        lo, hi = float(np.percentile(proj, 2)), float(np.percentile(proj, 98))
        out.append((u, hi - length / 2.0))
        out.append((u, lo + length / 2.0))
    return out


def choose_front(blobs: Sequence[Blob], hypotheses: Sequence[tuple[NDArray[np.float64], float]]
                 ) -> list[bool]:
    """Front (True) or back of every blob under the hypothesis with the most evidence.

    A blob is front under ``(u, c)`` when ``centroid . u > c + split``; a hypothesis scores
    the sum of the evidence of its front blobs minus that of its back blobs. Ties go to the
    earlier hypothesis.

    Raises
    ------
    ValidationError
        If there are no hypotheses.
    """
    if not hypotheses:
        raise ValidationError("choose_front needs at least one hypothesis", field="hypotheses")
    cen = np.array([b.centroid for b in blobs], dtype=np.float64).reshape(-1, 2)
    ev = np.array([b.evidence for b in blobs], dtype=np.float64)
    split = np.array([b.split for b in blobs], dtype=np.float64)
    best: list[bool] = []
    best_score = -np.inf
    for u, c in hypotheses:
        front = cen @ np.asarray(u, dtype=np.float64) > c + split
        score = float(np.where(front, ev, -ev).sum())
        if score > best_score:
            best_score, best = score, [bool(f) for f in front]
    return best


def _evidence(n_px: int, front_share: float) -> float:
    return float(np.sqrt(min(n_px, EVIDENCE_CAP_PX)) * (2.0 * front_share - 1.0))


def structured_parts(prob: NDArray[np.float32], target: NDArray[np.uint8],
                     points: NDArray[np.float64] | None, classes: ClassSet, *,
                     orient: bool = True,
                     argmax: tuple[NDArray[np.int64], NDArray[np.float32]] | None = None,
                     ) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """Part labels and confidences with the part vocabulary and front/back rules applied.

    Parameters
    ----------
    prob
        ``n_parts x H x W`` probabilities of part label ``k + 1`` given a target pixel.
    target
        HxW target labels (0: background).
    points
        HxWx3 world points of the pixels (NaN where there is no depth; only vehicle pixels
        are read), or ``None`` to skip the front/back rule.
    orient
        Apply the front/back rule (needs ``points``).
    argmax
        ``prob``'s argmax index and maximum over the parts, if already computed.

    Returns
    -------
    part, conf
        HxW uint8 part labels (0 off targets) and the probability of each label (``prob``'s
        maximum off targets).

    Raises
    ------
    ValidationError
        If the shapes do not fit the class set or each other.
    """
    n_parts = classes.n_part_labels - 1
    if prob.ndim != 3 or prob.shape[0] != n_parts or prob.shape[1:] != target.shape:
        raise ValidationError(f"prob must be {n_parts}x{target.shape[0]}x{target.shape[1]}, "
                              f"got {prob.shape}", field="prob")
    if points is not None and points.shape != (*target.shape, 3):
        raise ValidationError(f"points must be {target.shape[0]}x{target.shape[1]}x3, got "
                              f"{points.shape}", field="points")
    table, inst_cls = vocabulary_table(target, classes)
    if argmax is None:
        lab0 = prob.argmax(0)
        conf0 = np.take_along_axis(prob, lab0[None], 0)[0]
    else:
        lab0, conf0 = argmax
    lab = lab0.astype(np.int64)
    conf = conf0.astype(np.float32)
    on = target > 0
    bad = on & ~table[inst_cls, lab]  # the argmax is a part the target class does not have
    if bad.any():
        ys, xs = np.nonzero(bad)
        sub = prob[:, ys, xs] * table[inst_cls[ys, xs]].T
        lab[ys, xs] = sub.argmax(0)
        conf[ys, xs] = sub.max(0)
    part = np.where(on, lab + 1, 0).astype(np.uint8)
    if orient and points is not None:
        before = part.copy()
        _orient(prob, table, inst_cls, target, points, classes, part)
        changed = part != before
        if changed.any():
            ys, xs = np.nonzero(changed)
            conf[ys, xs] = prob[part[ys, xs].astype(np.int64) - 1, ys, xs]
    return part, conf


def _orient(prob: NDArray[np.float32], table: NDArray[np.bool_], inst_cls: NDArray[np.uint8],
            target: NDArray[np.uint8], points: NDArray[np.float64], classes: ClassSet,
            part: NDArray[np.uint8]) -> None:
    """The front/back rule, in place on ``part``."""
    pairs = classes.front_back_pairs()
    if not pairs:
        return
    lights = {classes.part_label("headlight")} if "headlight" in classes.parts else set()
    rear = [classes.part_label(c) for c in sorted(REAR_ONLY_PARTS) if c in classes.parts]
    vehicles = [classes.target_label(n) for n in TARGET_LENGTH_M if n in classes.targets]
    is_veh = np.isin(target, vehicles)
    n, comp, stats, _ = cv2.connectedComponentsWithStats(is_veh.astype(np.uint8),
                                                         connectivity=8)
    for j in range(1, n):
        x, y, bw, bh, _area = (int(v) for v in stats[j])
        win = (slice(y, y + bh), slice(x, x + bw))
        p = prob[:, win[0], win[1]] * table.T[:, inst_cls[win]]
        _orient_instance(p, target[win], points[win], comp[win] == j,
                         classes, vehicles, pairs, lights, rear, part[win])


def _orient_instance(p: NDArray[np.float32], target: NDArray[np.uint8],
                     points: NDArray[np.float64], inst: NDArray[np.bool_], classes: ClassSet,
                     vehicles: list[int], pairs: list[tuple[int, int]], lights: set[int],
                     rear: list[int], part: NDArray[np.uint8]) -> None:
    valid = np.isfinite(points[..., 0])
    inst_pts = points[inst & valid][:, :2]
    if len(inst_pts) < MIN_INSTANCE_POINTS:
        return
    counts = [int(np.count_nonzero(target[inst] == v)) for v in vehicles]
    name = classes.targets[vehicles[int(np.argmax(counts))] - 1]
    length = TARGET_LENGTH_M[name]
    splits = PAIR_SPLIT_M.get(name, {})
    vocab = TARGET_PARTS.get(name, frozenset(classes.parts))
    med = np.median(inst_pts, 0)
    inst_pts = inst_pts[np.linalg.norm(inst_pts - med, axis=1) <= RADIUS_LENGTHS * length]
    if len(inst_pts) < MIN_INSTANCE_POINTS:
        return
    merged = p.copy()  # each pair's two members as one class, under the front member's label
    for a, b in pairs:
        merged[a - 1] = p[a - 1] + p[b - 1]
        merged[b - 1] = -1.0
    mlab = merged.argmax(0) + 1
    pts = np.where(valid[..., None], points[..., :2], 0.0)
    blobs: list[Blob] = []
    decide: list[tuple[NDArray[np.int32], int, int, int]] = []  # (labels, blob, a, b)
    for a, b in [*pairs, *((r, 0) for r in rear)]:
        mask = inst & (mlab == a)
        if not mask.any():
            continue
        k, lab = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
        idx = lab.ravel()
        npx = np.bincount(idx, minlength=k)
        nval = np.bincount(idx, weights=valid.ravel().astype(np.float64), minlength=k)
        sx = np.bincount(idx, weights=pts[..., 0].ravel(), minlength=k)
        sy = np.bincount(idx, weights=pts[..., 1].ravel(), minlength=k)
        pa = np.bincount(idx, weights=p[a - 1].ravel().astype(np.float64), minlength=k)
        pb = (np.bincount(idx, weights=p[b - 1].ravel().astype(np.float64), minlength=k)
              if b else np.zeros(k))
        for t in range(1, k):
            share = pa[t] / (pa[t] + pb[t]) if pa[t] + pb[t] > 0 else 0.5
            if b == 0:  # a part only the back has: evidence of the back, never relabelled
                if nval[t]:
                    blobs.append(Blob((sx[t] / nval[t], sy[t] / nval[t]),
                                      -REAR_WEIGHT * float(np.sqrt(min(int(npx[t]),
                                                                       EVIDENCE_CAP_PX)))))
                    decide.append((lab, t, 0, 0))
                continue
            if not nval[t]:  # no depth: the blob's own majority
                if a not in lights:
                    part[lab == t] = a if share >= 0.5 else b
                continue
            w = LIGHT_WEIGHT if a in lights else 1.0
            front_name = classes.parts[a - 1]
            blobs.append(Blob((sx[t] / nval[t], sy[t] / nval[t]),
                              w * _evidence(int(npx[t]), share), splits.get(front_name, 0.0)))
            keep = a in lights or front_name not in vocab or classes.parts[b - 1] not in vocab
            decide.append((lab, t, 0, 0) if keep else (lab, t, a, b))
    if not any(a for _, _, a, _ in decide):
        return
    front = choose_front(blobs, orientation_hypotheses(inst_pts, length))
    for (lab, t, a, b), f in zip(decide, front, strict=True):
        if a:
            part[lab == t] = a if f else b
