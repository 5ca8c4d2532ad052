"""The engine's side read connection (``Engine.reader``), on which the mirror rebuild scans the
largest table beside the main connection's scans: it reads what the main connection reads and
never writes, whatever the database's mode."""

from __future__ import annotations

from pathlib import Path

import pytest

from lsg_db import MissionStore, ReadOnlyError, build_two_car_example


@pytest.mark.parametrize("read_only", [True, False])
def test_reader_reads_the_rows_the_main_connection_reads(tmp_path: Path, read_only: bool) -> None:
    build_two_car_example(tmp_path / "m", images=False).close()
    with MissionStore.open(tmp_path / "m", read_only=read_only) as store:
        engine = store._engine  # the store's engine: the side connection belongs to it
        query = "MATCH (n:Feature) RETURN n.id AS id, n.parent AS parent ORDER BY id"
        want = store.query(query).to_pylist()
        assert len(want) > 10
        with engine.reader() as reader:
            result = reader.execute(query, context="test")
            try:
                assert result.get_as_arrow().to_pylist() == want
            finally:
                result.close()
            for statement, word in (("CREATE (n:Target {id: 'x'})", "CREATE"),
                                    ("CHECKPOINT", "CHECKPOINT"),
                                    ("MATCH (n:Feature) DELETE n", "DELETE"),
                                    ("MATCH (n:Feature) /* x */ SET n.label = 'y'", "SET"),
                                    ("MATCH (n:Feature) RETURN 'unclosed", "unterminated")):
                with pytest.raises(ReadOnlyError, match=f"reads only, not .*{word}"):
                    reader.execute(statement, context="test")
            # a writing word inside a string or a comment is no clause
            for quoted in ("MATCH (n:Feature) WHERE n.label = 'DELETE' RETURN n.id",
                           "MATCH (n:Feature) RETURN n.id // SET"):
                reader.execute(quoted, context="test").close()
        assert store.query(query).to_pylist() == want  # nothing was written
