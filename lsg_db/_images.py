"""Image files of a mission: detections' and view poses' RGB frames as PNG, named by node id.

Images live beside the database, not in it: the engines' BLOB paths are poor (kuzu rejects
``bytes`` parameters; ladybug copies array/blob columns slowly), PNGs are viewable with any tool,
and the database stays small enough to open and scan fast. The node keeps the relative path.

An image path is confined to the mission's ``images/`` folder: :func:`check_image_path` is the
one rule for every ``image`` value that enters a mission (an import, a bulk load) and
:func:`image_file` the one way to turn it into a file, refusing symbolic links on the way.
"""

from __future__ import annotations

import os
import shutil
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ._errors import ValidationError
from ._model import check_mesh_path
from ._validate import as_mission_path

__all__ = ["IMAGES_DIR", "MAX_IMAGE_PATH", "PENDING_SUFFIX", "check_image_path", "image_file",
           "leftover_files", "mesh_file", "pending_path", "sweep_pending_images", "write_image",
           "write_image_bytes", "write_mesh_bytes"]

#: The folder of a mission that holds every image file.
IMAGES_DIR = "images"
#: The longest image path accepted (characters).
MAX_IMAGE_PATH = 1024
#: A frame writes its images as ``.<name>.pending`` before its commit and renames them after.
PENDING_SUFFIX = ".pending"
_TMP_SUFFIX = ".tmp"


def check_image_path(value: object, *, record: str | None = None, field: str = "image") -> str:
    """An image path as a node stores it: ``images/<name>...``, relative, POSIX separators.

    Refused: anything not a string, an absolute path, a ``..``, ``.`` or empty part, a
    backslash, a control character, a path not under ``images/`` or longer than
    :data:`MAX_IMAGE_PATH`.

    Examples
    --------
    >>> check_image_path("images/car-0/Level-0/pose-0.png")
    'images/car-0/Level-0/pose-0.png'
    >>> check_image_path("images/../../etc/passwd", record="car-0")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    lsg_db._errors.ValidationError: car-0.image: must be a path inside the mission's images/ ...
    """
    return as_mission_path(value, folder=IMAGES_DIR, max_length=MAX_IMAGE_PATH,
                           record=record, field=field)


def _refuse_links(root: Path, rel: str, *, record: str | None, field: str) -> Path:
    """``root / rel``, refusing a symbolic link (or a non-directory) at any part below root
    (``field`` names what the file is: ``image`` or ``mesh``)."""
    path = root
    parts = rel.split("/")
    for i, part in enumerate(parts):
        path = path / part
        try:
            mode = os.lstat(path).st_mode
        except FileNotFoundError:
            break
        if stat.S_ISLNK(mode):
            raise ValidationError(f"{path} is a symbolic link; {_kind(field)} are never read or "
                                  "written through links", record=record, field=field)
        last = i == len(parts) - 1
        if not last and not stat.S_ISDIR(mode):
            raise ValidationError(f"{path} is not a directory", record=record, field=field)
        if last and not stat.S_ISREG(mode):
            raise ValidationError(f"{path} is not a regular file", record=record, field=field)
    return root / rel


def _kind(field: str) -> str:
    return "meshes" if field == "mesh" else "images"


def mesh_file(root: Path, rel: object, *, record: str | None = None,
              field: str = "mesh") -> Path:
    """The file of mesh path ``rel`` in the mission (or dataset partition) at ``root``; the
    rules of :func:`image_file` for ``meshes/`` (``check_mesh_path``, no link below ``root``).

    Raises
    ------
    ValidationError
        ``rel`` breaks ``check_mesh_path``, or a part of the path below ``root`` is a symbolic
        link or of the wrong kind.
    """
    return _refuse_links(root, check_mesh_path(rel, record=record, field=field),
                         record=record, field=field)


def image_file(root: Path, rel: object, *, record: str | None = None,
               field: str = "image") -> Path:
    """The file of image path ``rel`` in the mission at ``root`` (it need not exist yet).

    Raises
    ------
    ValidationError
        ``rel`` breaks :func:`check_image_path`, or a part of the path below ``root`` is a
        symbolic link or of the wrong kind.
    """
    return _refuse_links(root, check_image_path(rel, record=record, field=field),
                         record=record, field=field)


def pending_path(path: Path) -> Path:
    """Where a frame writes image ``path`` before its commit (renamed to ``path`` after)."""
    return path.with_name(f".{path.name}{PENDING_SUFFIX}")


def leftover_files(root: Path) -> list[Path]:
    """Files under ``root/images`` that a killed writer left: a frame's ``.*.pending`` images
    and half-written ``.*.tmp`` files (links are listed, never followed)."""
    found = []
    for here, _dirs, files in os.walk(root / IMAGES_DIR, followlinks=False):
        for name in files:
            if name.startswith(".") and name.endswith((PENDING_SUFFIX, _TMP_SUFFIX)):
                found.append(Path(here) / name)
    return sorted(found)


def sweep_pending_images(root: Path, referenced: Callable[[list[str]], set[str]]) -> list[str]:
    """Finish or undo the image writes of frames a killed writer left, under the mission's
    writer lock: a pending image whose node the database holds (killed after its commit) is
    renamed into place, any other pending or temporary file removed. Returns what it did.

    ``referenced`` maps image paths (``images/...``) to those the database's nodes hold.
    """
    leftovers = leftover_files(root)
    if not leftovers:
        return []
    finals: dict[Path, str] = {}
    for file in leftovers:
        if file.name.endswith(PENDING_SUFFIX) and not file.is_symlink():
            final = file.with_name(file.name[1:-len(PENDING_SUFFIX)])
            finals[file] = final.relative_to(root).as_posix()
    keep = referenced(sorted(set(finals.values())))
    done = []
    for file in leftovers:
        rel = finals.get(file)
        if rel is not None and rel in keep and not os.path.lexists(root / rel):
            os.replace(file, root / rel)
            done.append(f"renamed {file.relative_to(root)} to {rel} (its frame was committed)")
        else:
            file.unlink()
            done.append(f"removed {file.relative_to(root)} (left by a killed writer)")
    return done


def write_image(path: Path, image: Any, *, pending: bool = False) -> Path:
    """Write a uint8 array as PNG (fast compression) or copy an image file, atomically; with
    ``pending``, to :func:`pending_path` (the caller renames it). Returns the file written.

    Raises
    ------
    ValidationError
        ``path`` has a ``..`` or ``.`` part (a node id made of such labels would place its
        image outside the mission's ``images/``).
    """
    rel = path.parts[path.parts.index(IMAGES_DIR):] if IMAGES_DIR in path.parts else path.parts
    if any(part in (".", "..") for part in rel):
        raise ValidationError(f"image path {path} has a '.' or '..' part; images stay inside "
                              "the mission's images/ folder", field="image")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}{_TMP_SUFFIX}")
    if isinstance(image, np.ndarray):
        from PIL import Image

        Image.fromarray(image).save(tmp, format="PNG", compress_level=1)
    else:
        shutil.copyfile(Path(image), tmp)
    dest = pending_path(path) if pending else path
    os.replace(tmp, dest)
    return dest


def write_image_bytes(root: Path, rel: str, data: bytes, *, record: str | None = None) -> Path:
    """Write ``data`` as image ``rel`` of the mission at ``root``, atomically, never through a
    link (checked again just before writing; the new file replaces whatever name is there)."""
    return _write_bytes(root, rel, data, image_file, record=record)


def write_mesh_bytes(root: Path, rel: str, data: bytes, *, record: str | None = None) -> Path:
    """Write ``data`` as mesh ``rel`` (``meshes/<name>.ply``) of the mission at ``root``, by
    the rules of :func:`write_image_bytes`."""
    return _write_bytes(root, rel, data, mesh_file, record=record)


def _write_bytes(root: Path, rel: str, data: bytes, where: Callable[..., Path], *,
                 record: str | None) -> Path:
    target = where(root, rel, record=record)
    target.parent.mkdir(parents=True, exist_ok=True)
    where(root, rel, record=record)  # a link made while the folders were created
    tmp = target.with_name(f".{target.name}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o644)
    try:
        os.write(fd, data)
    finally:
        os.close(fd)
    os.replace(tmp, target)
    return target
