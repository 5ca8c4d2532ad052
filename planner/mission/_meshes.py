"""The mesh files of a mission's targets: which named ones are missing, and the sweep of
files no target names (what a crash between writing a mesh and naming it leaves)."""

from __future__ import annotations

import os
import stat

from lsg_db import MESHES_DIR, MissionStore, Status, ValidationError, check_mesh_path

__all__ = ["missing_meshes", "sweep_meshes"]


def _named(store: MissionStore) -> dict[str, str]:
    """Target id -> the mesh path its node names (targets naming none are left out)."""
    out = {}
    for tid in store.targets() + store.targets(Status.PRUNED):
        rel = store.node(tid).properties.get("mesh")
        if rel is not None:
            out[tid] = str(rel)
    return out


def missing_meshes(store: MissionStore) -> list[tuple[str, str, str]]:
    """``(target, mesh path, problem)`` for every target whose ``mesh`` names a file that is
    not a regular file of the mission's ``meshes/`` (missing, a link, a hostile path)."""
    out = []
    for tid, rel in sorted(_named(store).items()):
        try:
            check_mesh_path(rel, record=tid)
        except ValidationError as exc:
            out.append((tid, rel, str(exc)))
            continue
        path = store.path / rel
        try:
            folder = os.lstat(store.path / MESHES_DIR).st_mode
            mode = os.lstat(path).st_mode
        except FileNotFoundError:
            out.append((tid, rel, f"{path} is missing"))
            continue
        if stat.S_ISLNK(folder) or not stat.S_ISREG(mode):
            out.append((tid, rel, f"{path} is not a regular file of the mission's meshes/"))
    return out


def sweep_meshes(store: MissionStore) -> list[str]:
    """Delete the files of ``meshes/`` that no target names (a mesh written but not named
    before a crash, a temporary file); returns their paths relative to the mission.

    Raises
    ------
    lsg_db.ValidationError
        ``meshes/`` is a symbolic link (nothing is deleted through it).
    """
    folder = store.path / MESHES_DIR
    try:
        mode = os.lstat(folder).st_mode
    except FileNotFoundError:
        return []
    if stat.S_ISLNK(mode) or not stat.S_ISDIR(mode):
        raise ValidationError(f"{folder} is a symbolic link or not a directory; nothing is "
                              "swept through it", field="mesh")
    named = set(_named(store).values())
    swept = []
    for entry in sorted(os.scandir(folder), key=lambda e: e.name):
        rel = f"{MESHES_DIR}/{entry.name}"
        if rel in named or not entry.is_file(follow_symlinks=False):
            continue
        os.unlink(entry.path)
        swept.append(rel)
    return swept
