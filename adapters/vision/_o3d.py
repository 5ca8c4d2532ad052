"""Open3D, imported with one OpenMP thread unless the user set ``OMP_NUM_THREADS``.

Open3D's OpenMP runtime reads ``OMP_NUM_THREADS`` once, when the library loads. Its point
clouds here are small (one target's masked depth): on a loaded 2-core machine a TSDF
integration of six 320x240 views took 2.5 s with two threads and 0.24 s with one, a DBSCAN
of a view 140 ms and 13 ms (``bench/localisation.py``; threads spinning against each other).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import open3d as o3d

__all__ = ["o3d"]
