"""Column storage of the in-memory mirror: contiguous numpy buffers, no Python object per cell.

A node is a row of its table's columns. Ids are the only per-node Python strings (the table's
id list); the mission-wide id index keeps no Python object per node but a sorted array of the
ids' hashes beside their node codes (:class:`IdCodes`); labels, classes and statuses are
small integer codes into a table of distinct values; a node's parent is the row number of its
parent in the parent table; an edge's ends are *codes* ``table_number << 32 | row``. Rows of one
local graph are found through a compressed (CSR) grouping by parent row, built in bulk with numpy.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc

from ._errors import ValidationError

__all__ = ["ROW_BITS", "ROW_MASK", "Codes", "Counts", "EdgeCols", "Floats", "Groups", "IdCodes",
           "IdIndex", "Ints", "Labels", "NodeCols", "ParentColumn", "RefColumn", "kinds_to_codes"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
ROW_BITS = 32
ROW_MASK = (1 << ROW_BITS) - 1


class _Growable:
    """A growable numpy buffer with amortised O(1) append."""

    __slots__ = ("_buf", "n")

    def __init__(self, shape: tuple[int, ...], dtype: Any, fill: Any) -> None:
        self._buf: npt.NDArray[Any] = np.full((16, *shape), fill, dtype=dtype)
        self.n = 0

    def _reserve(self, need: int) -> None:
        if need > len(self._buf):
            grown = np.empty((max(need, 2 * len(self._buf)), *self._buf.shape[1:]),
                             dtype=self._buf.dtype)
            grown[: self.n] = self._buf[: self.n]
            self._buf = grown

    def append(self, row: Any) -> None:
        self._reserve(self.n + 1)
        self._buf[self.n] = row
        self.n += 1

    def extend(self, rows: Any) -> None:
        rows = np.asarray(rows, dtype=self._buf.dtype).reshape(-1, *self._buf.shape[1:])
        need = self.n + len(rows)
        self._reserve(need)
        self._buf[self.n : need] = rows
        self.n = need

    def __len__(self) -> int:
        return self.n

    @property
    def values(self) -> npt.NDArray[Any]:
        """The filled rows (a view: do not keep it across appends)."""
        return self._buf[: self.n]

    @property
    def nbytes(self) -> int:
        return int(self._buf.nbytes)

    def __getitem__(self, i: Any) -> Any:
        return self._buf[: self.n][i]

    def __setitem__(self, i: Any, value: Any) -> None:
        self._buf[: self.n][i] = value


class Floats(_Growable):
    """Rows of ``k`` float64 values."""

    __slots__ = ()

    def __init__(self, k: int) -> None:
        super().__init__((k,), np.float64, np.nan)


class Ints(_Growable):
    """A column of int64 values."""

    __slots__ = ()

    def __init__(self) -> None:
        super().__init__((), np.int64, -1)


class Codes:
    """A column of strings (or None) stored as int32 codes into a table of distinct values."""

    __slots__ = ("_code_of", "_folded", "_folded_upto", "codes", "values")

    def __init__(self) -> None:
        self.values: list[str | None] = [None]  # code 0 is None
        self._code_of: dict[str | None, int] = {None: 0}
        self.codes = _Growable((), np.int32, 0)
        self._folded: dict[str, list[int]] = {}  # casefolded value -> codes, built on use
        self._folded_upto = 1  # values[1:_folded_upto] are in _folded

    def code(self, value: str | None) -> int:
        code = self._code_of.get(value)
        if code is None:
            code = self._code_of[value] = len(self.values)
            self.values.append(value)
        return code

    def append(self, value: str | None) -> None:
        self.codes.append(self.code(value))

    def find(self, value: str | None) -> int | None:
        """The code of ``value``, or None when no cell holds it (nothing is added)."""
        return self._code_of.get(value)

    def find_folded(self, value: str) -> list[int]:
        """Codes of the values equal to ``value`` ignoring case (``str.casefold``), in code
        order; the case-folded table is built on first use and grows with the values."""
        values, folded = self.values, self._folded
        for code in range(self._folded_upto, len(values)):
            known = values[code]
            if known is not None:
                folded.setdefault(known.casefold(), []).append(code)
        self._folded_upto = len(values)
        return list(folded.get(value.casefold(), ()))

    def extend_arrow(self, data: pa.Array | pa.ChunkedArray | None, n: int,
                     order: IntArray | None = None) -> None:
        """Append ``n`` values from an Arrow string column (None: ``n`` nulls), taken in
        ``order`` if given."""
        if data is None:
            self.codes.extend(np.zeros(n, dtype=np.int32))
            return
        encoded = pc.dictionary_encode(data)
        if isinstance(encoded, pa.ChunkedArray):
            encoded = encoded.combine_chunks()
            if isinstance(encoded, pa.ChunkedArray):  # pragma: no cover  (old pyarrow)
                encoded = encoded.chunk(0)
        remap = np.asarray([self.code(v) for v in encoded.dictionary.to_pylist()] or [0],
                           dtype=np.int32)
        idx = encoded.indices.fill_null(-1).to_numpy(zero_copy_only=False).astype(np.int64)
        if order is not None:
            idx = idx[order]
        self.codes.extend(np.where(idx < 0, 0, remap[np.maximum(idx, 0)]))

    def __len__(self) -> int:
        return len(self.codes)

    def __getitem__(self, i: int) -> str | None:
        return self.values[int(self.codes[i])]

    def __setitem__(self, i: int, value: str | None) -> None:
        self.codes[i] = self.code(value)

    def _decode(self, codes: npt.NDArray[np.int32]) -> list[str | None]:
        table = np.empty(len(self.values), dtype=object)
        table[:] = self.values
        out: list[str | None] = table[codes].tolist()
        return out

    def take(self, rows: Sequence[int] | IntArray) -> list[str | None]:
        return self._decode(self.codes.values[np.asarray(rows, dtype=np.int64)])

    def tolist(self) -> list[str | None]:
        return self._decode(self.codes.values)

    def __iter__(self) -> Iterator[str | None]:
        return iter(self.tolist())

    def __arrow_array__(self, type: pa.DataType | None = None) -> pa.Array:
        dictionary = pa.array(self.values, pa.string())
        return dictionary.take(pa.array(self.codes.values))

    @property
    def nbytes(self) -> int:
        return self.codes.nbytes


class Labels(Codes):
    """A column of labels: every node has one."""

    __slots__ = ()

    def __getitem__(self, i: int) -> str:
        value = self.values[int(self.codes[i])]
        return "" if value is None else value

    def take(self, rows: Sequence[int] | IntArray) -> list[str]:  # type: ignore[override]
        return super().take(rows)  # type: ignore[return-value]  # labels are never None

    def tolist(self) -> list[str]:  # type: ignore[override]
        return super().tolist()  # type: ignore[return-value]


class ParentColumn:
    """Parents of a table's nodes: row numbers in the parent table, read back as ids.

    A parent not yet in the mirror when its child arrives (a bulk load whose tables come in
    another order) is kept as its id in ``pending`` until :meth:`Mirror.resolve_parents`.
    """

    __slots__ = ("parent", "pending", "rows")

    def __init__(self, parent: NodeCols | None) -> None:
        self.parent = parent  # the parent table (None: the table's nodes have no parent)
        self.rows = Ints()
        self.pending: dict[int, str] = {}

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i: int) -> str | None:
        i = int(i)
        if i < 0:
            i += len(self.rows)
        r = int(self.rows[i])
        if r >= 0 and self.parent is not None:
            return self.parent.ids[r]
        return self.pending.get(i)

    def _decode(self, positions: IntArray) -> list[str | None]:
        rows = self.rows.values[positions]
        if self.parent is None:
            out: list[str | None] = [None] * len(rows)
        else:
            table = np.empty(len(self.parent.ids) + 1, dtype=object)
            table[:-1] = self.parent.ids
            table[-1] = None
            out = table[rows].tolist()  # row -1: the None at the end
        if self.pending:
            at = {int(p): k for k, p in enumerate(positions.tolist())}
            for i, pid in self.pending.items():
                if i in at:
                    out[at[i]] = pid
        return out

    def take(self, rows: Sequence[int] | IntArray) -> list[str | None]:
        return self._decode(np.asarray(rows, dtype=np.int64))

    def tolist(self) -> list[str | None]:
        return self._decode(np.arange(len(self.rows), dtype=np.int64))

    def __iter__(self) -> Iterator[str | None]:
        return iter(self.tolist())

    def __arrow_array__(self, type: pa.DataType | None = None) -> pa.Array:
        if self.parent is None or self.pending:
            return pa.array(self.tolist(), pa.string())
        rows = self.rows.values
        return self.parent.arrow_ids().take(pa.array(rows, mask=rows < 0))


class RefColumn:
    """One end of a layer's edges: node codes, read back as ids."""

    __slots__ = ("_arrow_of", "_id_of", "codes")

    def __init__(self, id_of: Callable[[int], str],
                 arrow_of: Callable[[IntArray], pa.Array]) -> None:
        self.codes = Ints()
        self._id_of = id_of
        self._arrow_of = arrow_of

    def __len__(self) -> int:
        return len(self.codes)

    def __getitem__(self, i: int) -> str:
        return self._id_of(int(self.codes[i]))

    def tolist(self) -> list[str]:
        out: list[str] = self._arrow_of(self.codes.values).to_pylist()
        return out

    def __iter__(self) -> Iterator[str]:
        return iter(self.tolist())

    def __arrow_array__(self, type: pa.DataType | None = None) -> pa.Array:
        return self._arrow_of(self.codes.values)


class NodeCols:
    """Columns of one node table."""

    def __init__(self, table: str, number: int, parent: NodeCols | None, *,
                 oriented: bool) -> None:
        self.table = table
        self.number = number  # the table's number in node codes
        self.ids: list[str] = []
        self.labels = Labels()
        self.parents = ParentColumn(parent)
        self.cls = Codes()
        self.status = Codes()
        self.position = Floats(3)
        # qx, qy, qz, qw of Agent and Pose nodes; other tables keep none (read as NaN)
        self.orientation = Floats(4) if oriented else None
        self.times = Floats(3)  # t_created, t_removed (nan: alive), t_inspected (nan: never)
        self._arrow_ids: pa.Array | None = None

    def __len__(self) -> int:
        return len(self.ids)

    def orientations(self, rows: IntArray) -> FloatArray:
        if self.orientation is None:
            return np.full((len(rows), 4), np.nan)
        out: FloatArray = self.orientation.values[rows]
        return out

    def set_arrow_ids(self, ids: pa.Array | None) -> None:
        """Keep ``ids`` (equal to :attr:`ids`, e.g. the Arrow column they were read from) as the
        cached :meth:`arrow_ids`; None drops the cache."""
        self._arrow_ids = ids

    def arrow_ids(self) -> pa.Array:
        """The ids as one Arrow string array (cached until the table grows)."""
        if self._arrow_ids is None or len(self._arrow_ids) != len(self.ids):
            self._arrow_ids = pa.array(self.ids, pa.string())
        return self._arrow_ids

    @property
    def nbytes(self) -> int:
        """Bytes held in numpy buffers (the id strings and the index are not counted)."""
        arrays: list[Codes | _Growable] = [self.labels, self.cls, self.status, self.position,
                                           self.times, self.parents.rows]
        if self.orientation is not None:
            arrays.append(self.orientation)
        return sum(a.nbytes for a in arrays) + 8 * len(self.ids)


class EdgeCols:
    """Edges of one layer; ``u`` is the FROM end (the parent, for parent-child edges)."""

    def __init__(self, id_of: Callable[[int], str],
                 arrow_of: Callable[[IntArray], pa.Array]) -> None:
        self.u = RefColumn(id_of, arrow_of)
        self.v = RefColumn(id_of, arrow_of)
        self.kind = _Growable((), np.int8, 0)
        self.graph = Ints()  # row of the local graph's parent in the layer's parent table
        self.values = Floats(2)  # weight (nan: symbolic), t_created

    def __len__(self) -> int:
        return len(self.kind)

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.u.codes, self.v.codes, self.kind, self.graph,
                                      self.values))


class Groups:
    """Row numbers grouped by an integer key (a parent's row): a bulk-built CSR part plus
    appended rows. ``get`` also takes a parent id, resolved by ``resolve``."""

    __slots__ = ("_extra", "_offsets", "_resolve", "_rows")

    def __init__(self, resolve: Callable[[str], int | None]) -> None:
        self._rows = np.empty(0, dtype=np.int64)
        self._offsets = np.zeros(1, dtype=np.int64)
        self._extra: dict[int, list[int]] = {}
        self._resolve = resolve

    def get(self, key: int | str) -> IntArray:
        """Rows under ``key``, ascending."""
        if isinstance(key, str):
            found = self._resolve(key)
            if found is None:
                return np.empty(0, dtype=np.int64)
            key = found
        extra = self._extra.get(key)
        if 0 <= key < len(self._offsets) - 1:
            base = self._rows[self._offsets[key] : self._offsets[key + 1]]
            return base if extra is None else np.concatenate([base, extra])
        return np.asarray(extra if extra is not None else (), dtype=np.int64)

    def get_many(self, keys: IntArray) -> tuple[IntArray, IntArray]:
        """:meth:`get` for many keys at once: the rows under each key in turn (in the order
        :meth:`get` gives them), and for each row the position of its key in ``keys``; one
        gather over the CSR part, no Python loop but over keys with appended rows."""
        keys = np.asarray(keys, dtype=np.int64)
        offsets = self._offsets
        if len(keys) == 1:  # one key: a slice
            key = int(keys[0])
            rows = self._rows[offsets[key] : offsets[key + 1]] if 0 <= key < len(offsets) - 1 \
                else np.empty(0, dtype=np.int64)
            which = np.zeros(len(rows), dtype=np.int64)
        else:
            top = len(offsets) - 1
            inside = (keys >= 0) & (keys < top)
            if inside.all():
                starts, ends = offsets[keys], offsets[keys + 1]
            else:
                starts = np.where(inside, offsets[np.where(inside, keys, 0)], 0)
                ends = np.where(inside, offsets[np.where(inside, keys + 1, 0)], 0)
            counts = ends - starts
            which = np.repeat(np.arange(len(keys), dtype=np.int64), counts)
            shift = starts - np.cumsum(counts) + counts  # row k of the batch: shift + k
            rows = self._rows[shift[which] + np.arange(len(which), dtype=np.int64)]
        if self._extra:
            more = [(k, extra) for k, key in enumerate(keys.tolist())
                    if (extra := self._extra.get(key)) is not None]
            if more:  # after each key's CSR rows, as get() puts them
                rows = np.concatenate([rows, *(np.asarray(e, dtype=np.int64) for _, e in more)])
                which = np.concatenate([which, *(np.full(len(e), k, dtype=np.int64)
                                                 for k, e in more)])
                order = np.argsort(which, kind="stable")
                rows, which = rows[order], which[order]
        return rows, which

    def run(self, first: int, last: int) -> IntArray:
        """:meth:`get_many` rows of the keys ``first, first + 1, ..., last`` (a level's poses
        are such a run of rows, as a bulk load lays them out): without appended rows one slice
        of the CSR part (a view of it: never write into it)."""
        offsets = self._offsets
        if not self._extra and first >= 0 and last < len(offsets) - 1:
            rows: IntArray = self._rows[offsets[first] : offsets[last + 1]]
            return rows
        return self.get_many(np.arange(first, last + 1, dtype=np.int64))[0]

    def append(self, key: int, row: int) -> None:
        self._extra.setdefault(key, []).append(row)

    def extend(self, keys: IntArray, start: int) -> None:
        """Add ``start + i`` under ``keys[i]`` for every i (keys < 0 are skipped). A bulk
        extend rebuilds the CSR part with numpy (appended rows folded in); a few rows go to
        the per-key lists."""
        keys = np.asarray(keys, dtype=np.int64)
        rows = np.arange(start, start + len(keys), dtype=np.int64)
        ok = keys >= 0
        if not ok.all():
            rows, keys = rows[ok], keys[ok]
        if not len(keys):
            return
        if len(keys) < 256 and len(self._rows):
            for key, row in zip(keys.tolist(), rows.tolist(), strict=True):
                self._extra.setdefault(key, []).append(row)
            return
        if not len(self._rows) and not self._extra:  # the first bulk load (a reopen): rows
            order = np.argsort(keys, kind="stable")  # ascend already; most keys do too
            self._rows = rows[order]
            self._offsets = np.concatenate([[0], np.cumsum(np.bincount(keys))]).astype(np.int64)
            return
        counts = np.diff(self._offsets)
        parts_k = [np.repeat(np.arange(len(counts), dtype=np.int64), counts), keys]
        parts_r = [self._rows, rows]
        for key, extra in self._extra.items():
            parts_k.append(np.full(len(extra), key, dtype=np.int64))
            parts_r.append(np.asarray(extra, dtype=np.int64))
        all_k, all_r = np.concatenate(parts_k), np.concatenate(parts_r)
        order = np.lexsort((all_r, all_k))
        self._rows = all_r[order]
        self._offsets = np.concatenate([[0], np.cumsum(np.bincount(all_k))]).astype(np.int64)
        self._extra = {}

    @property
    def nbytes(self) -> int:
        return int(self._rows.nbytes + self._offsets.nbytes) + 64 * len(self._extra)


class Counts:
    """A count per key (a parent's row), growable; a key past the end counts 0. The mirror
    keeps, per layer, how many children of each parent row were ever removed, so that a
    scoped read skips the per-row liveness test where none was."""

    __slots__ = ("_buf", "_total")

    def __init__(self) -> None:
        self._buf = np.zeros(16, dtype=np.int64)
        self._total = 0  # the sum of all counts: 0 answers every query at once

    def add(self, keys: IntArray) -> None:
        """Count each of ``keys`` once more (keys < 0 are skipped)."""
        keys = np.asarray(keys, dtype=np.int64).reshape(-1)
        keys = keys[keys >= 0]
        if not len(keys):
            return
        top = int(keys.max()) + 1
        if top > len(self._buf):
            self._grow(top)
        if len(keys) < 256:  # a few: O(keys), not O(top)
            np.add.at(self._buf, keys, 1)
        else:  # a bulk load's many
            self._buf[:top] += np.bincount(keys, minlength=top)
        self._total += len(keys)

    def add_one(self, key: int) -> None:
        """Count ``key`` once more (a key < 0 is skipped): :meth:`add` for one key."""
        if key < 0:
            return
        if key >= len(self._buf):
            self._grow(key + 1)
        self._buf[key] += 1
        self._total += 1

    def _grow(self, top: int) -> None:
        grown = np.zeros(max(top, 2 * len(self._buf)), dtype=np.int64)
        grown[: len(self._buf)] = self._buf
        self._buf = grown

    def __getitem__(self, key: int) -> int:
        return int(self._buf[key]) if 0 <= key < len(self._buf) else 0

    def any_in(self, first: int, last: int) -> bool:
        """Whether a key of ``first .. last`` (both >= 0) counts more than 0."""
        if not self._total:
            return False
        if first == last:
            return first < len(self._buf) and bool(self._buf[first])
        return bool(np.count_nonzero(self._buf[first : last + 1]))

    def any_of(self, keys: IntArray) -> bool:
        """Whether one of ``keys`` counts more than 0."""
        if not self._total:
            return False
        buf = self._buf
        keys = keys[(keys >= 0) & (keys < len(buf))]
        return bool(np.count_nonzero(buf[keys]))

    @property
    def nbytes(self) -> int:
        return int(self._buf.nbytes)


class IdCodes:
    """Node id -> node code (``table_number << 32 | row``), dict-like, without a Python object
    per node: the codes of bulk-loaded ids sit beside the sorted array of the ids' ``hash``
    (two int64 per node, against ~80 bytes for a dict entry and its int), found by binary search
    and checked against the id itself (``id_of``), so equal hashes cannot mix ids up. Ids added
    one at a time go to a small dict, folded into the arrays when it grows large.

    Ids are unique: setting an id that is present already replaces its code, as a dict does.
    """

    __slots__ = ("_codes", "_hashes", "_id_of", "_tail")
    TAIL_LIMIT = 1 << 16  # ids in the dict before it is folded (at least half the arrays)

    def __init__(self, id_of: Callable[[int], str]) -> None:
        self._id_of = id_of
        self._hashes = np.empty(0, dtype=np.int64)  # ascending
        self._codes = np.empty(0, dtype=np.int64)  # the code of the id of each hash
        self._tail: dict[str, int] = {}

    def _find(self, node_id: str) -> int:
        """Position of ``node_id`` in the bulk arrays, or -1."""
        h = hash(node_id)
        hashes = self._hashes
        i = int(hashes.searchsorted(h))
        n = len(hashes)
        while i < n and hashes[i] == h:
            if self._id_of(int(self._codes[i])) == node_id:
                return i
            i += 1
        return -1

    def get(self, node_id: str, default: int | None = None) -> int | None:
        code = self._tail.get(node_id)
        if code is not None:
            return code
        i = self._find(node_id)
        return default if i < 0 else int(self._codes[i])

    def __getitem__(self, node_id: str) -> int:
        code = self.get(node_id)
        if code is None:
            raise KeyError(node_id)
        return code

    def __contains__(self, node_id: object) -> bool:
        return isinstance(node_id, str) and self.get(node_id) is not None

    def __setitem__(self, node_id: str, code: int) -> None:
        i = self._find(node_id)
        if i >= 0:
            self._codes[i] = code
            return
        self._tail[node_id] = code
        if len(self._tail) > max(self.TAIL_LIMIT, len(self._hashes) // 2):  # amortised
            tail, self._tail = self._tail, {}
            self.extend(list(tail), np.fromiter(tail.values(), dtype=np.int64, count=len(tail)))

    def extend(self, ids: Sequence[str], codes: IntArray) -> None:
        """Add new ids (not present yet) with their codes, in bulk: hashes in one pass, one
        sort of the new part, then a linear merge with the sorted part (two runs)."""
        if not len(ids):
            return
        hashes = np.fromiter(map(hash, ids), dtype=np.int64, count=len(ids))
        order = np.argsort(hashes)
        if not len(self._hashes):
            self._hashes, self._codes = hashes[order], np.asarray(codes, dtype=np.int64)[order]
            return
        all_h = np.concatenate([self._hashes, hashes[order]])
        merge = np.argsort(all_h, kind="stable")  # timsort: a merge of the two sorted runs
        self._hashes = all_h[merge]
        self._codes = np.concatenate([self._codes, np.asarray(codes, dtype=np.int64)[order]])[merge]

    def codes(self) -> IntArray:
        """Every id's code, ascending (tables in number order, rows in order)."""
        tail = np.fromiter(self._tail.values(), dtype=np.int64, count=len(self._tail))
        return np.sort(np.concatenate([self._codes, tail]))

    def __iter__(self) -> Iterator[str]:
        return map(self._id_of, self.codes().tolist())

    def __len__(self) -> int:
        return len(self._hashes) + len(self._tail)

    @property
    def nbytes(self) -> int:
        return int(self._hashes.nbytes + self._codes.nbytes) + 100 * len(self._tail)


class IdIndex(Mapping[str, tuple[str, int]]):
    """The mission's ids -> (table, row), over the id codes."""

    __slots__ = ("_codes", "_tables")

    def __init__(self, codes: IdCodes, tables: Sequence[str]) -> None:
        self._codes = codes
        self._tables = tables

    def __getitem__(self, node_id: str) -> tuple[str, int]:
        code = self._codes[node_id]
        return self._tables[code >> ROW_BITS], code & ROW_MASK

    def __contains__(self, node_id: object) -> bool:
        return node_id in self._codes

    def __iter__(self) -> Iterator[str]:
        return iter(self._codes)

    def __len__(self) -> int:
        return len(self._codes)


def kinds_to_codes(kinds: pa.Array | pa.ChunkedArray, names: Sequence[str], where: str
                   ) -> npt.NDArray[np.int8]:
    """Edge kinds (strings) as codes (their index in ``names``)."""
    idx = pc.index_in(kinds, value_set=pa.array(list(names), pa.string()))
    if idx.null_count:
        bad = pc.filter(kinds, pc.is_null(idx))[0].as_py()
        raise ValidationError(f"{where}: unknown edge kind {bad!r}")
    return np.asarray(idx.to_numpy(zero_copy_only=False), dtype=np.int8)
