"""Progress of a running mission: a live panel on a terminal, plain lines otherwise."""

from __future__ import annotations

import time
from typing import Any, TextIO

__all__ = ["Progress"]


class Progress:
    """Shows phase, targets found/inspected, poses, features, wall and mission time.

    On a terminal (``stream.isatty()``) a rich live panel is redrawn at most 4 times a
    second; otherwise one line is printed per phase change.
    """

    def __init__(self, store: Any, *, stream: TextIO) -> None:
        self.store = store
        self.stream = stream
        self.start = time.perf_counter()
        self._last: tuple[str, str | None] | None = None
        self._live: Any = None
        self._drawn = 0.0
        if stream.isatty():
            from rich.console import Console
            from rich.live import Live

            self._live = Live(console=Console(file=stream), refresh_per_second=4,
                              transient=False)
            self._live.start()

    def _counts(self) -> tuple[int, int, int, int]:
        from lsg_db import Layer, Status

        stats = self.store.stats()
        found = len(self.store.targets())
        inspected = len(self.store.targets(Status.INSPECTED))
        return found, inspected, stats[Layer.POSE].order_union, stats[Layer.FEATURE].order_union

    def update(self, loop: Any) -> None:
        """Called after every step of the loop."""
        st = loop.state
        key = (st.phase.value, st.target)
        wall = time.perf_counter() - self.start
        if self._live is not None:
            now = time.perf_counter()
            if now - self._drawn < 0.25 and key == self._last:
                return
            self._drawn = now
            self._last = key
            found, inspected, poses, features = self._counts()
            from rich.table import Table

            table = Table(title="lsg mission", show_header=False)
            for name, value in (("phase", st.phase.value), ("target", st.target or "-"),
                                ("targets found / inspected", f"{found} / {inspected}"),
                                ("view poses", str(poses)), ("features", str(features)),
                                ("frames", str(st.frames)),
                                ("wall / mission", f"{wall:.1f} s / {loop.mission_time:.1f} s")):
                table.add_row(name, value)
            self._live.update(table)
            return
        if key == self._last:
            return
        self._last = key
        found, inspected, poses, features = self._counts()
        print(f"[{wall:7.1f}s wall {loop.mission_time:7.1f}s mission] {st.phase.value:<15} "
              f"target={st.target or '-':<10} found={found} inspected={inspected} "
              f"poses={poses} features={features}", file=self.stream, flush=True)

    def close(self) -> None:
        """Stop the live panel."""
        if self._live is not None:
            self._live.stop()
            self._live = None
