"""LSG construction: what the robot perceives becomes the layered graph, by the paper's rules.

:class:`LSGConstructor` is the one entry point; it composes modules with one job each:

- ``_records``: the input records (:class:`Detection`, :class:`PartObservation`,
  :class:`UtilityWeights`) and the results the rules return;
- ``_exploration``: the Target-layer rules (registration, traversal edges, prune, rank);
- ``_inspection``: the Level, Pose and Feature layers of one target, a small state machine;
- ``_recovery``: rebuilding the construction state from the store when a mission is reopened;
- ``_targets``: what the rules know about targets, cached from the store;
- ``_geometry``: the rules' vectorised geometry (polygons, point-in-polygon, neighbourhood
  suppression, utility terms), pure functions with no store.

The records and :class:`LSGConstructor` are re-exported by :mod:`lsg_db`; the geometry is public
here for benchmarks and tests that check it against independent references.
"""

from __future__ import annotations

from ._constructor import LSGConstructor
from ._geometry import (
    UtilityTerms,
    points_in_polygons,
    polygon_geometry,
    suppress_neighbours,
    utility_terms,
    view_pose_polygon,
)
from ._records import (
    Candidate,
    ConstructionState,
    Detection,
    Inspection,
    PartObservation,
    PruneDecision,
    PruneRule,
    Registration,
    TraversalEdge,
    UtilityWeights,
    ViewPose,
)

__all__ = [
    "Candidate",
    "ConstructionState",
    "Detection",
    "Inspection",
    "LSGConstructor",
    "PartObservation",
    "PruneDecision",
    "PruneRule",
    "Registration",
    "TraversalEdge",
    "UtilityTerms",
    "UtilityWeights",
    "ViewPose",
    "points_in_polygons",
    "polygon_geometry",
    "suppress_neighbours",
    "utility_terms",
    "view_pose_polygon",
]
