"""A plain engine session that knows only the documented schema can answer mission questions."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

from lsg_db import Layer, MissionStore


def test_plain_engine_session_answers_questions(two_car_path: Path, engine: str,
                                                tmp_path: Path) -> None:
    script = textwrap.dedent(f"""
        import json, {engine} as eng
        db = eng.Database({str(two_car_path / 'lsg.db')!r}, read_only=True)
        conn = eng.Connection(db)
        def rows(q):
            return conn.execute(q).get_all()
        out = {{}}
        out["bumper_poses"] = rows(
            "MATCH (t:Target {{label: 'car-1'}}), (l:Level), "
            "(p:Pose)-[:FEATURE_EDGE]->(f:Feature {{label: 'front-bumper-1'}}) "
            "WHERE l.parent = t.id AND p.parent = l.id RETURN p.id, p.pose")
        out["inspected"] = rows(
            "MATCH (t:Target) WHERE t.status = 'inspected' RETURN t.label ORDER BY t.label")
        out["traversal"] = rows(
            "MATCH (a:Target)-[e:TARGET_EDGE]->(b:Target) WHERE e.kind = 'traversal' "
            "RETURN a.label, b.label, e.weight")
        out["poses_car0"] = rows(
            "MATCH (l:Level)-[:POSE_EDGE]-(p:Pose) WHERE l.parent = 'car-0' RETURN count(p)")
        out["alive_targets"] = rows("MATCH (t:Target) WHERE t.t_removed IS NULL RETURN count(t)")
        print(json.dumps(out))
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            check=True, cwd=tmp_path)
    out = json.loads(result.stdout)
    with MissionStore.open(two_car_path, read_only=True) as store:
        poses = store.local_graph(Layer.POSE, "car-1/Level-0").children
    assert len(out["bumper_poses"]) == 1
    pose_id, pose = out["bumper_poses"][0]
    assert pose_id in poses and len(pose) == 7
    assert out["inspected"] == [["car-0"], ["car-1"]]
    assert abs(out["traversal"][0][2] - 9.798) < 1e-3
    assert out["poses_car0"] == [[2]]  # only the first and last pose touch the level
    assert out["alive_targets"] == [[2]]
