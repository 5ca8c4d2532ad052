"""The doctest namespace: every docstring example in the packages may use

- ``tmp``: a new temporary directory (a :class:`pathlib.Path`) for each docstring;
- ``store``: the paper's two-car mission (``lsg_db.build_two_car_example``), open read-only,
  shared by all doctests of the session (do not close it).

Doctests run with ``--doctest-modules`` over the packages (``[tool.pytest.ini_options]`` in
pyproject.toml); see ``docs/architecture.md#testing-the-architecture``.
"""

from __future__ import annotations

import gc
import importlib.util
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from lsg_db import MissionStore, build_two_car_example

#: Package paths whose modules import an optional extra at import time: doctest collection skips
#: them when the extra's package is missing (``make test`` installs every extra, so CI skips
#: nothing). A new extra-only subpackage (e.g. ``adapters/vision`` with torch) adds a line.
EXTRA_ONLY: dict[str, tuple[str, ...]] = {
    "pybullet": ("sim", "adapters/sim_robot.py", "adapters/segmenters.py"),
    "bosdyn": ("adapters/spot",),
    "grpc": ("adapters/spot",),
    "torch": ("adapters/vision",),
    "cv2": ("adapters/vision",),
    "open3d": ("adapters/vision",),
}
collect_ignore = sorted({path for module, paths in EXTRA_ONLY.items()
                         if importlib.util.find_spec(module) is None for path in paths})

#: Docstring examples that fail today in files other branches own: node id -> reason. Strict
#: xfails, so the fix turns them into a failure that says to drop the entry.
KNOWN_BROKEN: dict[str, str] = {}


#: Fixture scopes wider than a test but narrower than the session: a fixture of one of these
#: scopes is built once per worker that runs a test using it (see ``_shared_fixture_group``).
_SHARED_SCOPES = frozenset({"package", "module", "class"})


def _shared_fixture_group(item: pytest.Item) -> str | None:
    """The module's path when ``item`` uses a module-, class- or package-scoped fixture.

    ``make test`` runs the tests on two workers (pytest-xdist, ``--dist loadgroup``). A
    module-scoped fixture (a mission simulated once for several tests) would be built again on
    every worker that runs one of its tests; grouping those tests sends them to one worker, so
    it is built once, as in a serial run. Session-scoped fixtures are built once per worker
    either way and do not group.
    """
    info = getattr(item, "_fixtureinfo", None)
    if info is None:  # a doctest: only the session's fixtures
        return None
    for defs in info.name2fixturedefs.values():
        if defs and defs[-1].scope in _SHARED_SCOPES:
            return item.nodeid.split("::", 1)[0]
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        reason = KNOWN_BROKEN.get(item.nodeid)
        if reason is not None:
            item.add_marker(pytest.mark.xfail(strict=True, reason=reason))
    if config.pluginmanager.hasplugin("xdist"):
        for item in items:
            group = _shared_fixture_group(item)
            if group is not None and item.get_closest_marker("xdist_group") is None:
                item.add_marker(pytest.mark.xdist_group(group))
    # Modules with slow tests (whole missions) first, each module's tests kept together and in
    # their order: the workers take work from the front, so the long units start early and the
    # short ones fill the end of the run instead of one long test running alone at the end.
    # A stable sort of whole modules; a serial run only runs the modules in another order.
    slow = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: item.path not in slow)


def pytest_collection_finish(session: pytest.Session) -> None:
    """Move what collection made (every imported module: torch, Open3D, pybullet, the test
    items) out of the cyclic garbage collector's reach with :func:`gc.freeze`.

    Those objects live for the whole run, yet every full collection walks them again: with the
    extras imported, one ``gc.collect()`` takes about a third of a second, so a test that
    collects once per reopen cycle spent most of its time walking torch. Frozen objects are
    still freed by reference counting; what a test creates after this point is collected as
    before (``gc.collect()`` still frees a test's cycles and lets ``id()`` values be reused).
    """
    gc.collect()
    gc.freeze()


@pytest.fixture(scope="session")
def doctest_two_car(tmp_path_factory: pytest.TempPathFactory) -> Iterator[MissionStore]:
    """The two-car mission the doctests read, written once and open read-only."""
    path = tmp_path_factory.mktemp("doctest") / "two-car"
    build_two_car_example(path).close()
    with MissionStore.open(path, read_only=True) as store:
        yield store


@pytest.fixture(autouse=True)
def _doctest_names(request: pytest.FixtureRequest, doctest_namespace: dict[str, Any]) -> None:
    if getattr(request.node, "dtest", None) is None:  # not a doctest: nothing to set up
        return
    tmp: Path = request.getfixturevalue("tmp_path")
    doctest_namespace["tmp"] = tmp
    doctest_namespace["store"] = request.getfixturevalue("doctest_two_car")
