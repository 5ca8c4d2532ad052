"""Image files of a mission: detections' and view poses' RGB frames as PNG, named by node id.

Images live beside the database, not in it: the engines' BLOB paths are poor (kuzu rejects
``bytes`` parameters; ladybug copies array/blob columns slowly), PNGs are viewable with any tool,
and the database stays small enough to open and scan fast. The node keeps the relative path.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_image"]


def write_image(path: Path, image: Any) -> None:
    """Write a uint8 array as PNG (fast compression) or copy an image file, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    if isinstance(image, np.ndarray):
        from PIL import Image

        Image.fromarray(image).save(tmp, format="PNG", compress_level=1)
    else:
        shutil.copyfile(Path(image), tmp)
    os.replace(tmp, path)
