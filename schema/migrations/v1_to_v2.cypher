// Schema version 1 -> 2: the mission loop's event log (see schema/lsg.cypher).
CREATE NODE TABLE MissionEvent(
    id STRING PRIMARY KEY,
    t DOUBLE,
    phase STRING,
    kind STRING,
    target STRING,
    detail STRING
);
