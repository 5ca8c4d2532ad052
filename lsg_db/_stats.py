"""Graph order and size per layer, at any time and over the whole mission.

Every count comes from lifetimes, so "now", "as of t" and the timeline share one mechanism:

- a node lives over ``[t_created, t_removed)``;
- an edge lives from its ``t_created`` while both its ends live;
- a **parent copy** (the frontier node each local graph holds) lives while its
  parent lives and its local graph is non-empty: the union of its children's lifetimes, cut
  to the parent's (a graph that empties and later gains a child has a gap).

*Cumulative* order counts each local graph's parent copy in the layer of that graph, as the paper's
plots do; *union* order merges each copy with its original, so every node counts once, in its own
layer (the Agent in the Target layer). Edges never have copies: size is the same in both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc

from ._mirror import Mirror
from ._model import Layer

__all__ = ["LayerStats", "layer_stats", "timeline"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LayerStats:
    """Order and size of one layer at one time.

    Attributes
    ----------
    order
        Cumulative order: each local graph's nodes, its parent copy included (the paper's count).
    order_union
        Union order: the layer's own nodes, parent copies merged into the layer above.
    size
        Edges.
    local_graphs
        Non-empty local graphs of the layer.
    """

    layer: Layer
    order: int
    order_union: int
    size: int
    local_graphs: int


@dataclass(frozen=True)
class _Intervals:
    nodes: tuple[FloatArray, FloatArray]
    copies: tuple[FloatArray, FloatArray]
    edges: tuple[FloatArray, FloatArray]


def _end(removed: FloatArray) -> FloatArray:
    return np.where(np.isnan(removed), np.inf, removed)


def _intervals(mirror: Mirror, layer: Layer) -> _Intervals:
    cols = mirror.nodes[layer.table]
    times = cols.times.values
    starts = times[:, 0]
    ends = _end(times[:, 1])
    if layer is Layer.TARGET:  # the Agent is a node of the Target layer itself
        agent = mirror.nodes[Layer.TARGET.parent_table].times.values
        starts = np.concatenate([agent[:, 0], starts])
        ends = np.concatenate([_end(agent[:, 1]), ends])
    copy_starts = np.empty(0)
    copy_ends = np.empty(0)
    if layer is not Layer.TARGET and len(cols):
        # a parent's copy counts while at least one child lives (not before the parent's birth,
        # not after its removal): the union of its children's intervals, which has gaps when a
        # local graph empties and later gains a child
        encoded = pc.dictionary_encode(pa.array(cols.parents, pa.string()))
        codes = encoded.indices.to_numpy(zero_copy_only=False)
        ptable = mirror.nodes[layer.parent_table]
        prow = [mirror.where[p][1] for p in encoded.dictionary.to_pylist()]
        ptimes = ptable.times[np.asarray(prow, dtype=np.int64)]
        seg_code, seg_start, seg_end = _union_per_group(codes, starts, ends)
        copy_starts = np.maximum(seg_start, ptimes[seg_code, 0])
        copy_ends = np.minimum(seg_end, _end(ptimes[seg_code, 1]))
        keep = copy_starts < copy_ends
        copy_starts, copy_ends = copy_starts[keep], copy_ends[keep]
    ecols = mirror.edges[layer]
    evals = ecols.values.values
    e_end = np.empty(0)
    if len(ecols):
        tables = [mirror.nodes[layer.parent_table], cols]
        ids = pa.array(tables[0].ids + tables[1].ids, pa.string())
        removed = np.concatenate([tables[0].times.values[:, 1], tables[1].times.values[:, 1]])
        iu = pc.index_in(pa.array(ecols.u, pa.string()), value_set=ids).to_numpy()
        iv = pc.index_in(pa.array(ecols.v, pa.string()), value_set=ids).to_numpy()
        e_end = np.fmin(removed[iu], removed[iv])
    return _Intervals(
        nodes=(starts, ends),
        copies=(copy_starts, copy_ends),
        edges=(evals[:, 1], _end(e_end)),
    )


def _union_per_group(codes: npt.NDArray[np.int64], starts: FloatArray,
                     ends: FloatArray) -> tuple[npt.NDArray[np.int64], FloatArray, FloatArray]:
    """Merge the half-open intervals ``[start, end)`` of each group into disjoint segments.

    Returns each segment's group code, start and end. Vectorised: times become ranks, each
    group's ranks are shifted above the previous group's, so one running maximum over the
    sorted intervals finds where a segment ends without a Python loop.
    """
    order = np.lexsort((starts, codes))
    codes, starts, ends = codes[order], starts[order], ends[order]
    values, ranks = np.unique(np.concatenate([starts, ends]), return_inverse=True)
    span = np.int64(len(values) + 1)
    key_start = codes * span + ranks[: len(starts)]
    key_end = codes * span + ranks[len(starts):]
    reach = np.maximum.accumulate(key_end)
    new = np.ones(len(starts), dtype=bool)
    new[1:] = (codes[1:] != codes[:-1]) | (key_start[1:] > reach[:-1])
    first = np.flatnonzero(new)
    last = np.append(first[1:] - 1, len(starts) - 1)
    seg_end = values[reach[last] - codes[last] * span]
    return codes[first], starts[first], seg_end


def _count(interval: tuple[FloatArray, FloatArray], at: FloatArray) -> npt.NDArray[np.int64]:
    starts = np.sort(interval[0])
    ends = np.sort(interval[1])
    born = np.searchsorted(starts, at, side="right")
    gone = np.searchsorted(ends, at, side="right")
    return (born - gone).astype(np.int64)


def layer_stats(mirror: Mirror, t: float | None = None) -> dict[Layer, LayerStats]:
    """Order and size of every layer, now (``t=None``) or as of mission time ``t``."""
    at = np.asarray([np.finfo(np.float64).max if t is None else t])
    out = {}
    for layer in Layer:
        iv = _intervals(mirror, layer)
        union = int(_count(iv.nodes, at)[0])
        copies = int(_count(iv.copies, at)[0])
        out[layer] = LayerStats(
            layer=layer,
            order=union + copies,
            order_union=union,
            size=int(_count(iv.edges, at)[0]),
            local_graphs=copies if layer is not Layer.TARGET else int(union > 0),
        )
    return out


def timeline(mirror: Mirror) -> pa.Table:
    """Order (cumulative and union) and size of each layer at every time the graph changed.

    Returns an Arrow table with columns ``t``, ``layer``, ``order``, ``order_union``, ``size``,
    one row per (change time, layer), sorted by time: ready for ``.to_pandas()`` and plotting.
    """
    per_layer = {layer: _intervals(mirror, layer) for layer in Layer}
    events: list[FloatArray] = []
    for iv in per_layer.values():
        for starts, ends in (iv.nodes, iv.copies, iv.edges):
            events.append(starts)
            events.append(ends[np.isfinite(ends)])
    times = np.unique(np.concatenate(events)) if events else np.empty(0)
    columns: dict[str, list[object]] = {"t": [], "layer": [], "order": [], "order_union": [],
                                        "size": []}
    counts = {
        layer: (_count(iv.nodes, times), _count(iv.copies, times), _count(iv.edges, times))
        for layer, iv in per_layer.items()
    }
    for i, t in enumerate(times):
        for layer in Layer:
            union, copies, size = counts[layer]
            columns["t"].append(float(t))
            columns["layer"].append(layer.value)
            columns["order"].append(int(union[i] + copies[i]))
            columns["order_union"].append(int(union[i]))
            columns["size"].append(int(size[i]))
    return pa.table(
        {
            "t": pa.array(columns["t"], pa.float64()),
            "layer": pa.array(columns["layer"], pa.string()),
            "order": pa.array(columns["order"], pa.int64()),
            "order_union": pa.array(columns["order_union"], pa.int64()),
            "size": pa.array(columns["size"], pa.int64()),
        }
    )
