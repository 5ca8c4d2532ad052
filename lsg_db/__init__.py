"""lsg-db: an embedded graph database for Layered Semantic Graphs.

The store keeps a mission's LSG (layers Target > Level > Pose > Feature, each lower local graph
nested in a node of the layer above) in an embedded Kùzu-family database, mirrors it in memory
for planning, and answers questions about it at any mission time.

>>> from lsg_db import Layer
>>> store.local_graph(Layer.TARGET).labels  # the two-car mission, open read-only
('spot', 'car-0', 'car-1')
"""

from __future__ import annotations

from ._catalogue import (
    CORE_COLUMNS,
    EDGE_KINDS,
    Catalogue,
    Column,
    EdgeRule,
    EdgeShape,
    NodeTable,
    RelTable,
    catalogue_of,
    default_catalogue,
)
from ._cypher_lex import CypherLexError, CypherToken, tokenize_cypher
from ._engine import ENGINES, EngineConfig, engine_name, writing_statement
from ._errors import (
    CypherError,
    CypherSyntaxError,
    DuplicateLabelError,
    EngineError,
    EngineMismatchError,
    LSGError,
    MemoryLimitError,
    MissingExtraError,
    MissionExistsError,
    MissionLockedError,
    MissionNotFoundError,
    QueryLimitError,
    QueryTimeoutError,
    ReadOnlyError,
    RecoveryPendingError,
    SchemaVersionError,
    StatusTransitionError,
    TransactionError,
    UnknownNodeError,
    ValidationError,
)
from ._events import MissionEvent, Phase
from ._example import build_two_car_example
from ._local_graph import LocalGraphs
from ._mirror import LocalGraph
from ._mission import Manifest, remove_mission
from ._model import (
    MESHES_DIR,
    Agent,
    Edge,
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    Level,
    LevelEdge,
    Node,
    Pose,
    PoseEdge,
    Status,
    Target,
    TargetEdge,
    check_mesh_path,
)
from ._parquet import export_parquet, import_parquet
from ._schema import Schema, default_schema
from ._stats import LayerStats
from ._store import MissionStore, migrate_mission
from ._synthetic import synthetic_lsg
from ._terminal import Terminal
from ._transaction import Transaction
from ._validate import as_pose
from ._verify import Invariant, Violation, repair_mission, verify_mission
from ._view import LabelsUnder, LayerNodes, LSGView
from .construction import (
    Candidate,
    ConstructionState,
    Detection,
    Inspection,
    LSGConstructor,
    PartObservation,
    PruneDecision,
    PruneRule,
    Registration,
    TraversalEdge,
    UtilityWeights,
    ViewPose,
)

__all__ = [
    "CORE_COLUMNS",
    "EDGE_KINDS",
    "ENGINES",
    "MESHES_DIR",
    "Agent",
    "Candidate",
    "Catalogue",
    "Column",
    "ConstructionState",
    "CypherError",
    "CypherLexError",
    "CypherSyntaxError",
    "CypherToken",
    "Detection",
    "DuplicateLabelError",
    "Edge",
    "EdgeKind",
    "EdgeRule",
    "EdgeShape",
    "EngineConfig",
    "EngineError",
    "EngineMismatchError",
    "Feature",
    "FeatureEdge",
    "Inspection",
    "Invariant",
    "LSGConstructor",
    "LSGError",
    "LSGView",
    "LabelsUnder",
    "Layer",
    "LayerNodes",
    "LayerStats",
    "Level",
    "LevelEdge",
    "LocalGraph",
    "LocalGraphs",
    "Manifest",
    "MemoryLimitError",
    "MissingExtraError",
    "MissionEvent",
    "MissionExistsError",
    "MissionLockedError",
    "MissionNotFoundError",
    "MissionStore",
    "Node",
    "NodeTable",
    "PartObservation",
    "Phase",
    "Pose",
    "PoseEdge",
    "PruneDecision",
    "PruneRule",
    "QueryLimitError",
    "QueryTimeoutError",
    "ReadOnlyError",
    "RecoveryPendingError",
    "Registration",
    "RelTable",
    "Schema",
    "SchemaVersionError",
    "Status",
    "StatusTransitionError",
    "Target",
    "TargetEdge",
    "Terminal",
    "Transaction",
    "TransactionError",
    "TraversalEdge",
    "UnknownNodeError",
    "UtilityWeights",
    "ValidationError",
    "ViewPose",
    "Violation",
    "as_pose",
    "build_two_car_example",
    "catalogue_of",
    "check_mesh_path",
    "default_catalogue",
    "default_schema",
    "engine_name",
    "export_parquet",
    "import_parquet",
    "migrate_mission",
    "remove_mission",
    "repair_mission",
    "synthetic_lsg",
    "tokenize_cypher",
    "verify_mission",
    "writing_statement",
]
