"""Errors of the learned-perception adapters (all :class:`lsg_db.LSGError`)."""

from __future__ import annotations

import importlib.util

from lsg_db import LSGError, MissingExtraError, ValidationError

__all__ = [
    "INSTALL_HINT",
    "FrameError",
    "ModelFileError",
    "ModelNotFoundError",
    "require_vision",
]

INSTALL_HINT = "pip install 'lsg-db[vision]'"


class FrameError(ValidationError):
    """A frame (or mask) handed to perception is malformed; nothing was computed."""


class ModelFileError(ValidationError):
    """A model checkpoint is corrupt, of another format or of another class set."""


class ModelNotFoundError(LSGError, FileNotFoundError):
    """A model checkpoint does not exist."""


def require_vision(*modules: str) -> None:
    """Raise :class:`lsg_db.MissingExtraError` unless ``modules`` (default: all) import.

    Parameters
    ----------
    modules
        Top-level module names among ``torch``, ``cv2``, ``open3d``.
    """
    names = modules or ("torch", "cv2", "open3d")
    missing = [m for m in names if importlib.util.find_spec(m) is None]
    if missing:
        raise MissingExtraError(
            f"learned perception needs {', '.join(missing)}, which is not installed: "
            f"{INSTALL_HINT}"
        )
