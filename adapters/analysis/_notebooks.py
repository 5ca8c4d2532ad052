"""Running the analysis notebooks headless.

The notebooks are jupytext percent ``.py`` files under ``notebooks/`` (in a wheel:
``adapters/analysis/notebooks/``). :func:`run_notebook` reads one with ``jupytext.read`` and
executes it with ``nbclient`` in an ipykernel of this Python, the mission passed as
``$LSG_MISSION``; a cell error raises :class:`NotebookError` naming the cell and the error.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from lsg_db import LSGError, MissingExtraError

from ._mission import MISSION_ENV, mission_path

__all__ = ["NOTEBOOKS", "NotebookError", "notebook_path", "run_notebook"]

#: The analysis notebooks, by name.
NOTEBOOKS = ("mission_analysis", "lsg_explorer", "fleet")


class NotebookError(LSGError, RuntimeError):
    """A notebook cell raised: the message names the notebook, the cell and the error."""


def notebook_path(name: str) -> Path:
    """The file of a notebook by name (``mission_analysis``) or path."""
    given = Path(name)
    if given.suffix == ".py" and given.is_file():
        return given
    here = Path(__file__).resolve().parent
    for folder in (here.parents[1] / "notebooks", here / "notebooks"):
        candidate = folder / f"{name}.py"
        if candidate.is_file():
            return candidate
    raise LSGError(f"no notebook {name!r} (known: {', '.join(NOTEBOOKS)})")


def _imports() -> tuple[Any, Any]:
    try:
        import jupytext
        import nbclient
    except ImportError as exc:
        raise MissingExtraError(
            f"running notebooks needs {exc.name}: pip install 'lsg-db[analysis]'") from exc
    return jupytext, nbclient


def run_notebook(name: str, *, mission: str | os.PathLike[str] | None = None,
                 env: Mapping[str, str] | None = None, timeout: float = 300.0) -> Any:
    """Execute a notebook on a mission and return the executed ``nbformat`` notebook.

    Raises
    ------
    MissionNotFoundError
        ``mission`` is not a mission directory.
    NotebookError
        A cell raised (its assertion failed, or the mission lacks what it needs).
    """
    jupytext, nbclient = _imports()
    path = notebook_path(name)
    environ = {**os.environ, **(env or {})}
    if mission is not None:
        environ[MISSION_ENV] = str(Path(mission_path(mission)).resolve())
    environ.setdefault("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    environ["PYDEVD_DISABLE_FILE_VALIDATION"] = "1"
    nb = jupytext.read(path)
    from jupyter_client.manager import KernelManager

    # the kernel talks over Unix sockets in a private folder (not TCP on localhost)
    sockets = Path(tempfile.mkdtemp(prefix="lsg-kernel-"))
    km = KernelManager(kernel_name="python3", transport="ipc", ip=str(sockets / "kernel"))
    client = nbclient.NotebookClient(nb, km=km, timeout=timeout,
                                     resources={"metadata": {"path": str(Path.cwd())}})
    try:
        client.execute(env=environ)
    except nbclient.exceptions.CellExecutionError as exc:
        lines = [ln for ln in str(exc).splitlines() if ln.strip()]
        cause = f"{exc.ename}: {exc.evalue}" if getattr(exc, "ename", None) else lines[-1]
        cell = next((i for i, c in enumerate(nb.cells) if any(
            o.get("output_type") == "error" for o in c.get("outputs", []))), None)
        raise NotebookError(f"notebook {path.name} failed in cell {cell}: {cause}") from None
    finally:
        if km.has_kernel:
            km.shutdown_kernel(now=True)
        shutil.rmtree(sockets, ignore_errors=True)
    return nb
