"""3-D localisation of a segmented instance from its masked depth.

The implementation lives with the mission loop (:mod:`planner.mission`), which localises every
detection over the ports; this module keeps the adapters' import path.
"""

from __future__ import annotations

from planner.mission import Localisation, backproject, localise, localise_instance

__all__ = ["Localisation", "backproject", "localise", "localise_instance"]
