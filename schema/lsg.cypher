// lsg-db schema, version 3.
// The Layered Semantic Graph as a property graph (see docs/architecture.md).
// Layers: Target > Level > Pose > Feature. Each local graph of a lower layer is nested in one node
// of the layer above (its `parent`, the layer frontier node). Edges are intra-layer: an edge joins
// two nodes of one local graph, or a local graph's parent with one of its children.
// Time: `t_created` / `t_removed` are mission seconds; `t_removed` is NULL while a node is alive.
// Nothing is deleted: pruning sets `t_removed` (and `removed_reason`). An edge is alive from its
// `t_created` while both its ends are alive.
// Images are PNG files in the mission directory; `image` holds the path relative to it.
// A target's mesh (since version 3) is a binary PLY file fused from its view poses' RGB-D frames;
// `mesh` holds its path relative to the mission directory (`meshes/<target-id>.ply`), or NULL.
// A target's view-pose polygon is two flat lists, `polygon_x` and `polygon_y` (vertex i is
// (polygon_x[i], polygon_y[i])): both engines lose nested DOUBLE[][] values SET on a row that
// was NULL there once the row has been checkpointed.
// MissionEvent (since version 2) is the mission loop's log: one row per phase change,
// registration, prune decision, level completion, planning call or operator query, written in
// the transaction of the graph change it explains; `detail` is a JSON object as text.
// Statements are separated by ';'. Keep the version line above: lsg_db reads it.

CREATE NODE TABLE LSGMeta(
    key STRING PRIMARY KEY,
    value STRING
);

CREATE NODE TABLE Agent(
    id STRING PRIMARY KEY,
    label STRING,
    parent STRING,
    t_created DOUBLE,
    t_removed DOUBLE,
    removed_reason STRING,
    position DOUBLE[3],
    pose DOUBLE[7]
);

CREATE NODE TABLE Target(
    id STRING PRIMARY KEY,
    label STRING,
    parent STRING,
    t_created DOUBLE,
    t_removed DOUBLE,
    removed_reason STRING,
    class STRING,
    status STRING,
    t_inspected DOUBLE,
    position DOUBLE[3],
    confidence DOUBLE,
    mask_area INT64,
    image_width INT64,
    image_height INT64,
    utility DOUBLE,
    polygon_x DOUBLE[],
    polygon_y DOUBLE[],
    image STRING,
    mesh STRING
);

CREATE NODE TABLE Level(
    id STRING PRIMARY KEY,
    label STRING,
    parent STRING,
    t_created DOUBLE,
    t_removed DOUBLE,
    removed_reason STRING,
    level_index INT64,
    position DOUBLE[3]
);

CREATE NODE TABLE Pose(
    id STRING PRIMARY KEY,
    label STRING,
    parent STRING,
    t_created DOUBLE,
    t_removed DOUBLE,
    removed_reason STRING,
    pose_index INT64,
    position DOUBLE[3],
    pose DOUBLE[7],
    image STRING
);

CREATE NODE TABLE Feature(
    id STRING PRIMARY KEY,
    label STRING,
    parent STRING,
    t_created DOUBLE,
    t_removed DOUBLE,
    removed_reason STRING,
    class STRING,
    position DOUBLE[3],
    confidence DOUBLE,
    mask_area INT64
);

CREATE NODE TABLE MissionEvent(
    id STRING PRIMARY KEY,
    t DOUBLE,
    phase STRING,
    kind STRING,
    target STRING,
    detail STRING
);

CREATE REL TABLE TARGET_EDGE(
    FROM Agent TO Target,
    FROM Target TO Target,
    kind STRING,
    weight DOUBLE,
    t_created DOUBLE
);

CREATE REL TABLE LEVEL_EDGE(
    FROM Target TO Level,
    FROM Level TO Level,
    kind STRING,
    weight DOUBLE,
    t_created DOUBLE
);

CREATE REL TABLE POSE_EDGE(
    FROM Level TO Pose,
    FROM Pose TO Pose,
    kind STRING,
    weight DOUBLE,
    t_created DOUBLE
);

CREATE REL TABLE FEATURE_EDGE(
    FROM Pose TO Feature,
    kind STRING,
    weight DOUBLE,
    t_created DOUBLE
);
