"""Visualisation of missions: Rerun recordings (``lsg viz MISSION --rrd FILE.rrd``).

``rerun-sdk`` comes with the ``viz`` extra and is imported only when a recording is written;
without it :func:`record_mission` raises :class:`lsg_db.MissingExtraError` naming the install.
"""

from __future__ import annotations

from ._record import (
    ENTITY_ROOT,
    RERUN_VERSION,
    Recording,
    check_recording_path,
    layer_entity,
    record_mission,
)

__all__ = ["ENTITY_ROOT", "RERUN_VERSION", "Recording", "check_recording_path", "layer_entity",
           "record_mission"]
