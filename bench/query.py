"""Query-language latency: parse and resolve p50/p99 on the two-car mission and on the synthetic
1,000-target LSG, each path with three figures:

- **first**: the first call after opening (parse: in a fresh process, the grammar's load
  included; resolve: on a fresh open of the mission, the label indexes built on the way);
- **cold**: a new question each time (another target, level or part), the indexes earlier,
  different questions built kept, as in a session;
- **warm**: the same question repeated (the p50/p99/cpu columns).

Run ``python bench/query.py [--n N] [--targets 1000] [--cache DIR]``; prints JSON, then a table.
The synthetic mission takes ~30 s to build; it is cached in ``DIR`` (default: a folder under
the system's temp directory) and reused while it has the right size. The mission-wide index an
unscoped name (``visit front-bumper-1``) needs is reported apart (first unscoped resolve).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import random
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import lark

import dsl
from lsg_db import LSGError, MissionStore, build_two_car_example, synthetic_lsg

#: The parse target (p50 of every statement form), microseconds.
PARSE_TARGET_US = 100.0
#: One statement of every form the grammar has (and the paper's query in its three spellings).
PARSE = {
    "paper query": "Visit front-bumper-1 in Level-0 of car-1",
    "display label": "visit Target-D-car-0",
    "path form": "visit car-1/Level-0/front-bumper-1",
    "go to": "go to car-1 as of 100",
    "inspect": "inspect car-0",
    "return to base": "return to base",
    "filter": "list targets where class = car and confidence > 0.8",
    "list (scope, distance, limit)": "list features of car-1 where distance to robot < 3 limit 5",
    "list (not, or, in)": "list targets where not (status = pruned or class in (car, truck))",
    "count": "count poses of Level-0 of car-1",
    "show": "show car-1",
    "path to": "path to tailgate-1 of car-1",
    "nearest": "nearest tailgate to car-0 where confidence > 0.5",
    "cypher": "cypher MATCH (t:Target) RETURN t.label",
}


def _percentiles(work: Callable[[], Any], n: int) -> dict[str, float]:
    for _ in range(min(50, n)):
        work()
    times, cpu = [], []
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    for _ in range(n):
        t, c = clock(), cpu_clock()
        work()
        cpu.append(cpu_clock() - c)
        times.append(clock() - t)
    times.sort()
    cpu.sort()
    return {"p50_us": times[len(times) // 2] / 1e3,
            "p99_us": times[min(len(times) - 1, int(len(times) * 0.99))] / 1e3,
            "mean_us": statistics.fmean(times) / 1e3,
            # this thread's CPU time: what the call costs when the machine is shared (the
            # wall-clock figures include time the scheduler gave to other processes)
            "cpu_p50_us": cpu[len(cpu) // 2] / 1e3}


def _load() -> str:
    """The 1/5/15-minute load average (where the system has one): timings on a shared machine
    are read against it."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except (AttributeError, OSError):
        return "n/a"


def _resolve_work(resolver: dsl.Resolver, text: str) -> Callable[[], Any]:
    statement = dsl.parse(text)
    assert isinstance(statement, (dsl.Visit, dsl.GoTo, dsl.Inspect, dsl.ReturnToBase))
    resolver.resolve(statement)  # must resolve (raises otherwise)
    return lambda: resolver.resolve(statement)


def _once(work: Callable[[], Any]) -> float:
    t = time.perf_counter()
    with contextlib.suppress(LSGError):  # an ambiguity is the answer for an unscoped name
        work()
    return (time.perf_counter() - t) * 1e3


def _synthetic(cache: Path, n_targets: int) -> tuple[Path, float | None]:
    path = cache / f"synthetic-{n_targets}"
    marker = path / "bench-complete"
    if marker.exists():
        return path, None
    if path.exists():
        import shutil

        shutil.rmtree(path)
    cache.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    synthetic_lsg(path, n_targets).close()
    marker.write_text("ok")
    return path, time.perf_counter() - t


def run(n: int = 2000, n_targets: int = 1000, cache: Path | None = None) -> dict[str, Any]:
    cache = cache or Path(tempfile.gettempdir()) / "lsg-bench-dsl"
    results: dict[str, Any] = {
        "python": platform.python_version(), "machine": platform.machine(),
        "lark": lark.__version__,
        "parser": "lark public API: lalr, contextual lexer, inline transformer, cache=True",
        "n": n, "load_average": _load(), "parse": {}, "resolve": {},
    }
    for name, text in PARSE.items():
        results["parse"][name] = {"statement": text, **_percentiles(lambda t=text: dsl.parse(t), n)}
    worst = max(row["p50_us"] for row in results["parse"].values())
    results["parse_target"] = {"p50_us_at_most": PARSE_TARGET_US, "worst_p50_us": worst,
                               "met": worst <= PARSE_TARGET_US}

    with tempfile.TemporaryDirectory() as tmp:
        store = build_two_car_example(Path(tmp) / "two-car", images=False)
        try:
            r = dsl.Resolver(store)
            two = {
                "paper query": "Visit front-bumper-1 in Level-0 of car-1",
                "display label (as of 100)": "visit Target-D-car-0 as of 100",
                "path form": "visit car-1/Level-0/front-bumper-1",
                "return to base": "return to base",
            }
            results["resolve"]["two-car"] = {
                name: {"statement": text, **_percentiles(_resolve_work(r, text), n)}
                for name, text in two.items()}
        finally:
            store.close()

    path, built = _synthetic(cache, n_targets)
    results["synthetic"] = {"targets": n_targets, "path": str(path), "build_s": built}
    results["parse_first_ms"] = _parse_first(PARSE["paper query"])
    k = n_targets // 2
    big = {  # each form with the target (and part) it asks about: a new question per k
        "paper query": lambda j: f"Visit front-bumper-{j % 3} in Level-0 of car-{j}",
        "display label": lambda j: f"visit Target-I-car-{j}",
        "path form": lambda j: f"visit car-{j}/Level-{j % 3}/hood-{j % 5}",
        "return to base": lambda j: "return to base",
    }
    first: dict[str, float] = {}
    open_s: list[float] = []
    for name, text in big.items():  # a fresh open per form: its first resolve builds its indexes
        t = time.perf_counter()
        store = MissionStore.open(path, read_only=True)
        open_s.append(time.perf_counter() - t)
        try:
            statement = dsl.parse(text(k))
            assert isinstance(statement, (dsl.Visit, dsl.ReturnToBase))
            first[name] = _once(lambda s=statement, st=store: dsl.Resolver(st).resolve(s))
        finally:
            store.close()
    results["synthetic"]["open_s"] = statistics.median(open_s)
    store = MissionStore.open(path, read_only=True)
    try:
        unscoped = dsl.parse("visit front-bumper-1")
        assert isinstance(unscoped, dsl.Visit)
        results["synthetic"]["first_unscoped_resolve_ms"] = _once(
            lambda: dsl.Resolver(store).resolve(unscoped))
        r = dsl.Resolver(store)
        rng = random.Random(0)
        picks = rng.sample(range(n_targets), min(n_targets, max(20, n // 10)))
        rows: dict[str, Any] = {}
        for name, text in big.items():
            statements = [dsl.parse(text(j)) for j in picks]
            cold = []
            for statement in statements:
                t = time.perf_counter_ns()
                r.resolve(statement)  # type: ignore[arg-type]
                cold.append((time.perf_counter_ns() - t) / 1e3)
            cold.sort()
            rows[name] = {"statement": text(k), "first_ms": first[name],
                          "cold_p50_us": cold[len(cold) // 2],
                          "cold_p99_us": cold[min(len(cold) - 1, int(len(cold) * 0.99))],
                          "cold_n": len(cold), **_percentiles(_resolve_work(r, text(k)), n)}
        results["resolve"][f"synthetic-{n_targets}"] = rows
    finally:
        store.close()
    return results


def _parse_first(text: str) -> float:
    """The first parse in a fresh process (the grammar loaded from lark's cache), ms."""
    code = (f"import time, dsl; t = time.perf_counter(); dsl.parse({text!r}); "
            "print((time.perf_counter() - t) * 1e3)")
    runs = [float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 check=True).stdout.split()[-1]) for _ in range(3)]
    return statistics.median(runs)


def table(results: dict[str, Any]) -> str:
    lines = [f"load average {results['load_average']}",
             f"{'what':<52} {'p50 µs':>9} {'p99 µs':>9} {'cpu p50':>9}"]
    for name, row in results["parse"].items():
        lines.append(f"{'parse  ' + name:<52} {row['p50_us']:>9.1f} {row['p99_us']:>9.1f} "
                     f"{row['cpu_p50_us']:>9.1f}")
    for mission, rows in results["resolve"].items():
        for name, row in rows.items():
            label = f"resolve {mission}: {name}"
            lines.append(f"{label:<52} {row['p50_us']:>9.1f} {row['p99_us']:>9.1f} "
                         f"{row['cpu_p50_us']:>9.1f}")
    target = results["parse_target"]
    lines.append(f"parse target p50 <= {target['p50_us_at_most']:.0f} µs for every form: "
                 f"{'met' if target['met'] else 'NOT met'} (worst {target['worst_p50_us']:.1f})")
    lines.append(f"parse first (fresh process, grammar load included): "
                 f"{results['parse_first_ms']:.1f} ms")
    syn = results["synthetic"]
    lines.append(f"synthetic-{syn['targets']}: open {syn['open_s']:.2f} s"
                 + (f", built in {syn['build_s']:.1f} s" if syn["build_s"] else " (cached)")
                 + f"; first unscoped resolve (mission-wide index) "
                   f"{syn['first_unscoped_resolve_ms']:.0f} ms")
    lines.append(f"{'resolve synthetic (first after open / cold / warm)':<52} {'first ms':>9} "
                 f"{'cold p50':>9} {'cold p99':>9} {'warm p50':>9}")
    for name, row in results["resolve"][f"synthetic-{syn['targets']}"].items():
        lines.append(f"{'  ' + name:<52} {row['first_ms']:>9.2f} {row['cold_p50_us']:>8.1f}µ "
                     f"{row['cold_p99_us']:>8.1f}µ {row['p50_us']:>8.1f}µ")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000, help="timed calls per figure")
    parser.add_argument("--targets", type=int, default=1000, help="synthetic LSG size")
    parser.add_argument("--cache", type=Path, default=None, help="where to keep the synthetic")
    args = parser.parse_args(argv)
    results = run(args.n, args.targets, args.cache)
    print(json.dumps(results, indent=2))
    print()
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
