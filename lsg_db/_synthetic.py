"""Synthetic LSGs at any scale, for tests and benchmarks.

``N`` inspected targets on a square grid (``spacing`` metres apart), traversal edges between grid
neighbours, ``L`` levels each, ``P`` view poses per level on a ring around the target, and ``F``
features per pose. The structure follows the construction rules exactly (symbolic agent–target,
target–level and pose–feature edges; weighted level–level, level–first/last pose and pose–pose
edges), so planners and queries see the same shapes as in a real mission. Built as Arrow columns
and bulk-loaded, not row by row.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pyarrow as pa

from ._bulk import conform_edges, conform_nodes
from ._model import AGENT_TABLE, Agent, EdgeKind, Layer, Status
from ._store import MissionStore

__all__ = ["synthetic_lsg"]

AGENT = AGENT_TABLE
TARGET, LEVEL, POSE, FEATURE = (layer.table for layer in Layer)
SYMBOLIC, WEIGHTED, TRAVERSAL = (kind.value for kind in EdgeKind)

_PARTS = ("front-bumper", "hood", "front-left-door", "front-right-door", "tailgate",
          "rear-bumper", "windshield", "roof")


def _fsl(values: np.ndarray, width: int) -> pa.Array:
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float64).reshape(-1))
    return pa.FixedSizeListArray.from_arrays(flat, width)


def _edges(u: list[str] | np.ndarray, v: list[str] | np.ndarray, kind: str,
           weight: np.ndarray | None, t: np.ndarray) -> pa.Table:
    n = len(u)
    return pa.table({
        "from": pa.array(u, pa.string()),
        "to": pa.array(v, pa.string()),
        "kind": pa.array([kind] * n, pa.string()),
        "weight": pa.array(weight if weight is not None else np.full(n, np.nan),
                           pa.float64(), from_pandas=True),
        "t_created": pa.array(t, pa.float64()),
    })


def synthetic_lsg(
    path: str | os.PathLike[str],
    n_targets: int,
    *,
    levels: int = 3,
    poses: int = 40,
    features: int = 6,
    spacing: float = 20.0,
    ring_radius: float = 4.0,
    level_height: float = 2.0,
    seed: int = 0,
    engine: str | None = None,
) -> MissionStore:
    """Create a mission at ``path`` holding a synthetic LSG and return the open store.

    Target ``i`` is ``car-i`` at grid cell (i mod side, i div side); its levels are
    ``car-i/Level-l``; poses ``car-i/Level-l/pose-p``; features ``<part>-<k>`` where k counts the
    part within (target, level). Times grow with the construction order.
    """
    if n_targets < 1 or levels < 1 or poses < 2 or features < 0:
        raise ValueError("need n_targets >= 1, levels >= 1, poses >= 2, features >= 0")
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(n_targets))
    idx = np.arange(n_targets)
    grid = np.column_stack([(idx % side) * spacing, (idx // side) * spacing, np.zeros(n_targets)])
    centre = grid + np.array([spacing, spacing, 0.75])
    tids = [f"car-{i}" for i in idx]
    t_target = 1.0 + idx * 10.0
    store = MissionStore.create(path, agent=Agent(label="agent"), scenario="synthetic",
                                params={"n_targets": n_targets, "levels": levels, "poses": poses,
                                        "features": features, "seed": seed}, engine=engine)
    try:
        catalogue = store.catalogue
        angles = 2 * math.pi * np.arange(poses) / poses
        ring = np.column_stack([np.cos(angles), np.sin(angles)]) * ring_radius
        polygon_x = [[float(cx + x) for x in ring[:, 0]] for cx, _, _ in centre]
        polygon_y = [[float(cy + y) for y in ring[:, 1]] for _, cy, _ in centre]
        targets = pa.table({
            "id": tids, "label": tids, "parent": ["agent"] * n_targets,
            "t_created": t_target, "t_removed": pa.nulls(n_targets, pa.float64()),
            "class": ["car"] * n_targets, "status": [Status.INSPECTED.value] * n_targets,
            "t_inspected": t_target + 9.0, "position": _fsl(centre, 3),
            "confidence": rng.uniform(0.6, 0.99, n_targets),
            "mask_area": rng.integers(2000, 50000, n_targets),
            "image_width": np.full(n_targets, 640), "image_height": np.full(n_targets, 480),
            "utility": rng.uniform(0, 1, n_targets), "polygon_x": polygon_x, "polygon_y": polygon_y,
        })
        # levels
        ti = np.repeat(idx, levels)
        li = np.tile(np.arange(levels), n_targets)
        lids = [f"car-{t}/Level-{lv}" for t, lv in zip(ti, li, strict=True)]
        lpos = centre[ti] + np.column_stack([np.zeros((len(ti), 2)), 0.7 + li * level_height])
        t_level = t_target[ti] + 1.0 + li * 0.1
        level_tab = pa.table({
            "id": lids, "label": [f"Level-{lv}" for lv in li], "parent": [tids[t] for t in ti],
            "t_created": t_level, "t_removed": pa.nulls(len(lids), pa.float64()),
            "level_index": li, "position": _fsl(lpos, 3),
        })
        # poses
        lj = np.repeat(np.arange(len(lids)), poses)
        pj = np.tile(np.arange(poses), len(lids))
        pids = [f"{lids[lv]}/pose-{p}" for lv, p in zip(lj, pj, strict=True)]
        ppos = lpos[lj] + np.column_stack([ring[pj], np.zeros(len(pj))])
        yaw = np.arctan2(-ring[pj, 1], -ring[pj, 0])
        quat = np.column_stack([np.zeros((len(pj), 2)), np.sin(yaw / 2), np.cos(yaw / 2)])
        t_pose = t_level[lj] + 0.001 * (pj + 1)
        pose_tab = pa.table({
            "id": pids, "label": [f"pose-{p}" for p in pj], "parent": [lids[lv] for lv in lj],
            "t_created": t_pose, "t_removed": pa.nulls(len(pids), pa.float64()),
            "pose_index": pj, "position": _fsl(ppos, 3),
            "pose": _fsl(np.column_stack([ppos, quat]), 7),
        })
        # features: part f of pose p is the (p*features + f) // len(parts)-th sighting of it
        fp = np.repeat(np.arange(len(pids)), features)
        ff = np.tile(np.arange(features), len(pids))
        within = (pj[fp] * features + ff)
        part_i = within % len(_PARTS)
        k = within // len(_PARTS)
        flabels = [f"{_PARTS[a]}-{b}" for a, b in zip(part_i, k, strict=True)]
        fids = [f"{pids[p]}/{lab}" for p, lab in zip(fp, flabels, strict=True)]
        fpos = ppos[fp] * 0.5 + lpos[lj[fp]] * 0.5
        feature_tab = pa.table({
            "id": fids, "label": flabels, "parent": [pids[p] for p in fp],
            "t_created": t_pose[fp], "t_removed": pa.nulls(len(fids), pa.float64()),
            "class": [_PARTS[a] for a in part_i], "position": _fsl(fpos, 3),
            "confidence": rng.uniform(0.5, 0.99, len(fids)),
            "mask_area": rng.integers(500, 20000, len(fids)),
        })
        nodes = {
            TARGET: conform_nodes(catalogue.table(Layer.TARGET), targets),
            LEVEL: conform_nodes(catalogue.table(Layer.LEVEL), level_tab),
            POSE: conform_nodes(catalogue.table(Layer.POSE), pose_tab),
            FEATURE: conform_nodes(catalogue.table(Layer.FEATURE), feature_tab),
        }
        # edges
        gx = idx % side
        right = idx[(gx + 1 < side) & (idx + 1 < n_targets)]
        up = idx[idx + side < n_targets]
        ta = np.concatenate([right, up])
        tb = np.concatenate([right + 1, up + side])
        t_edges = {
            (AGENT, TARGET): _edges(["agent"] * n_targets, tids, SYMBOLIC, None, t_target),
            (TARGET, TARGET): _edges(
                [tids[a] for a in ta], [tids[b] for b in tb], TRAVERSAL,
                np.linalg.norm(centre[ta] - centre[tb], axis=1),
                np.maximum(t_target[ta], t_target[tb]) + 9.5),
        }
        same = np.nonzero(li[:-1] + 1 == li[1:])[0]
        l_edges = {
            (TARGET, LEVEL): _edges([tids[t] for t in ti], lids, SYMBOLIC, None, t_level),
            (LEVEL, LEVEL): _edges(
                [lids[a] for a in same], [lids[a + 1] for a in same], WEIGHTED,
                np.full(len(same), level_height), t_level[same + 1]),
        }
        first = np.nonzero(pj == 0)[0]
        last = np.nonzero(pj == poses - 1)[0]
        chain = np.nonzero(pj[:-1] + 1 == pj[1:])[0]
        p_edges = {
            (LEVEL, POSE): _edges(
                [lids[lj[a]] for a in np.concatenate([first, last])],
                [pids[a] for a in np.concatenate([first, last])], WEIGHTED,
                np.full(len(first) + len(last), ring_radius),
                t_pose[np.concatenate([first, last])]),
            (POSE, POSE): _edges(
                [pids[a] for a in chain], [pids[a + 1] for a in chain], WEIGHTED,
                np.linalg.norm(ppos[chain] - ppos[chain + 1], axis=1), t_pose[chain + 1]),
        }
        f_edges = {(POSE, FEATURE): _edges([pids[p] for p in fp], fids, SYMBOLIC, None,
                                               t_pose[fp])}
        edges = {
            layer: {pair: conform_edges(catalogue.edges(layer), data)
                    for pair, data in groups.items()}
            for layer, groups in ((Layer.TARGET, t_edges), (Layer.LEVEL, l_edges),
                                  (Layer.POSE, p_edges), (Layer.FEATURE, f_edges))
        }
        store.bulk_load(nodes, edges)
    except BaseException:
        store.close()
        raise
    return store
