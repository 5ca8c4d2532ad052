"""Graph order and size per layer, at any time and over the whole mission.

Every count comes from lifetimes, so "now", "as of t" and the timeline share one definition:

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

from ._mirror import Mirror
from ._mirror_columns import ROW_BITS, ROW_MASK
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


def _node_times(mirror: Mirror, layer: Layer) -> tuple[FloatArray, FloatArray]:
    """Starts and ends of the layer's own nodes (the Agent's in the Target layer)."""
    times = mirror.nodes[layer.table].times.values
    starts, ends = times[:, 0], _end(times[:, 1])
    if layer is Layer.TARGET:  # the Agent is a node of the Target layer itself
        agent = mirror.nodes[Layer.TARGET.parent_table].times.values
        starts = np.concatenate([agent[:, 0], starts])
        ends = np.concatenate([_end(agent[:, 1]), ends])
    return starts, ends


def _edge_times(mirror: Mirror, layer: Layer) -> tuple[FloatArray, FloatArray]:
    """Starts and ends of the layer's edges: from ``t_created`` until an end is removed. The
    ends are node codes (table number, row): their removal times are read by row, no id."""
    ecols = mirror.edges[layer]
    if not len(ecols):
        return np.empty(0), np.empty(0)
    removed = [cols.times.values[:, 1] for cols in mirror.nodes.values()]
    numbers = [cols.number for cols in mirror.nodes.values()]
    bases = np.zeros(max(numbers) + 1, dtype=np.int64)
    bases[numbers] = np.concatenate([[0], np.cumsum([len(r) for r in removed])[:-1]])
    flat = np.concatenate(removed)

    def removal(codes: npt.NDArray[np.int64]) -> FloatArray:
        out: FloatArray = flat[bases[codes >> ROW_BITS] + (codes & ROW_MASK)]
        return out

    e_end = np.fmin(removal(ecols.u.codes.values), removal(ecols.v.codes.values))
    return ecols.values.values[:, 1], _end(e_end)


def _intervals(mirror: Mirror, layer: Layer) -> _Intervals:
    cols = mirror.nodes[layer.table]
    starts, ends = _node_times(mirror, layer)
    copy_starts = np.empty(0)
    copy_ends = np.empty(0)
    if layer is not Layer.TARGET and len(cols):
        # a parent's copy counts while at least one child lives (not before the parent's birth,
        # not after its removal): the union of its children's intervals, which has gaps when a
        # local graph empties and later gains a child; children grouped by their parent's row
        prow = cols.parents.rows.values
        has = prow >= 0
        ptimes = mirror.nodes[layer.parent_table].times.values
        seg_code, seg_start, seg_end = _union_per_group(prow[has], starts[has], ends[has])
        copy_starts = np.maximum(seg_start, ptimes[seg_code, 0])
        copy_ends = np.minimum(seg_end, _end(ptimes[seg_code, 1]))
        keep = copy_starts < copy_ends
        copy_starts, copy_ends = copy_starts[keep], copy_ends[keep]
    return _Intervals(
        nodes=(starts, ends),
        copies=(copy_starts, copy_ends),
        edges=_edge_times(mirror, layer),
    )


def _alive_at(starts: FloatArray, ends: FloatArray, at: float) -> int:
    """Intervals begun by ``at`` less those ended by it (as :func:`_count`, for one time)."""
    return int(np.count_nonzero(starts <= at)) - int(np.count_nonzero(ends <= at))


def _copies_at(mirror: Mirror, layer: Layer, at: float) -> int:
    """Parent copies alive at ``at``: parents alive then with a child alive then (the union
    of the children's intervals, cut to the parent's, contains ``at``)."""
    cols = mirror.nodes[layer.table]
    times = cols.times.values
    prow = cols.parents.rows.values
    alive = (times[:, 0] <= at) & (at < _end(times[:, 1])) & (prow >= 0)
    ptimes = mirror.nodes[layer.parent_table].times.values
    copy = np.zeros(len(ptimes), dtype=bool)
    copy[prow[alive]] = True
    copy &= (ptimes[:, 0] <= at) & (at < _end(ptimes[:, 1]))
    return int(np.count_nonzero(copy))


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
    at = float(np.finfo(np.float64).max if t is None else t)
    out = {}
    for layer in Layer:  # one time: count with masks over the columns, no sort, no id
        union = _alive_at(*_node_times(mirror, layer), at)
        copies = _copies_at(mirror, layer, at) if layer is not Layer.TARGET else 0
        out[layer] = LayerStats(
            layer=layer,
            order=union + copies,
            order_union=union,
            size=_alive_at(*_edge_times(mirror, layer), at),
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
