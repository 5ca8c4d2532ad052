// Schema version 2 -> 3: a target's mesh file (see schema/lsg.cypher).
ALTER TABLE Target ADD mesh STRING;
