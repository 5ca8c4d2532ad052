"""The Cypher schema files: ``schema/lsg.cypher`` and ``schema/migrations/v<N>_to_v<N+1>.cypher``.

They are data, not Python: shipped in the wheel as ``lsg_db/_schema_files`` and read from the
repository's ``schema/`` in a development checkout. Loaded once per directory.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path

from ._errors import SchemaVersionError

__all__ = ["SCHEMA_DIR", "Schema", "TableDeclaration", "default_schema", "split_statements"]

_VERSION_LINE = re.compile(r"^//\s*lsg-db schema, version (\d+)\.", re.MULTILINE)
_MIGRATION = re.compile(r"^v(\d+)_to_v(\d+)\.cypher$")
_CREATE = re.compile(r"^CREATE (NODE|REL) TABLE (\w+)\s*\((.*)\)\s*$", re.S)
_PAIR = re.compile(r"^FROM\s+(\w+)\s+TO\s+(\w+)$")


def _find_schema_dir() -> Path:
    here = Path(__file__).resolve().parent
    for candidate in (here / "_schema_files", here.parent / "schema"):
        if (candidate / "lsg.cypher").is_file():
            return candidate
    raise FileNotFoundError(f"lsg-db is installed without its schema files (looked near {here})")


SCHEMA_DIR = _find_schema_dir()


def split_statements(text: str) -> list[str]:
    """Split a Cypher script on ';', dropping ``//`` comment lines and empty statements."""
    lines = [line for line in text.splitlines() if not line.lstrip().startswith("//")]
    return [s.strip() for s in "\n".join(lines).split(";") if s.strip()]


@dataclass(frozen=True)
class TableDeclaration:
    """One ``CREATE NODE TABLE`` / ``CREATE REL TABLE`` statement as written.

    ``kind`` is ``"NODE"`` or ``"REL"``; ``columns`` holds (name, Cypher type, primary key);
    ``pairs`` the (FROM, TO) node tables of a relationship table.
    """

    kind: str
    name: str
    columns: tuple[tuple[str, str, bool], ...]
    pairs: tuple[tuple[str, str], ...]


def _split_top_level(body: str) -> list[str]:
    """Split a table body on the commas outside brackets."""
    parts: list[str] = []
    current: list[str] = []
    depth = 0
    for ch in body:
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(current).strip())
            current = []
        else:
            current.append(ch)
    if "".join(current).strip():
        parts.append("".join(current).strip())
    return parts


@dataclass(frozen=True)
class Schema:
    """A schema directory: the current DDL and the migration steps to it."""

    directory: Path
    version: int
    statements: tuple[str, ...]

    @classmethod
    def load(cls, directory: Path) -> Schema:
        return _load(Path(directory).resolve())

    def declarations(self) -> tuple[TableDeclaration, ...]:
        """Every ``CREATE NODE/REL TABLE`` statement of the DDL as declared, in order (the
        typed view with layers and edge rules is :class:`lsg_db.Catalogue`)."""
        out = []
        for statement in self.statements:
            m = _CREATE.match(statement)
            if not m:
                continue
            kind, name, body = m.groups()
            columns: list[tuple[str, str, bool]] = []
            pairs: list[tuple[str, str]] = []
            for part in _split_top_level(body):
                pair = _PAIR.match(part)
                if pair is not None:
                    pairs.append((pair.group(1), pair.group(2)))
                    continue
                words = part.split()
                if len(words) < 2:
                    raise SchemaVersionError(
                        f"{self.directory / 'lsg.cypher'}: cannot read {part!r} in table {name}")
                columns.append((words[0], words[1],
                                " ".join(words[2:4]).upper() == "PRIMARY KEY"))
            out.append(TableDeclaration(kind, name, tuple(columns), tuple(pairs)))
        return tuple(out)

    def node_tables(self) -> dict[str, list[tuple[str, str]]]:
        """Node table name -> [(column, type)] as the DDL declares them."""
        return {d.name: [(c, t) for c, t, _ in d.columns]
                for d in self.declarations() if d.kind == "NODE"}

    def rel_tables(self) -> dict[str, list[tuple[str, str]]]:
        """Relationship table name -> [(column, type)] (properties only)."""
        return {d.name: [(c, t) for c, t, _ in d.columns]
                for d in self.declarations() if d.kind == "REL"}

    def migration_steps(self, from_version: int) -> list[tuple[int, list[str]]]:
        """The statements that bring a ``from_version`` database to :attr:`version`, step by
        step. Raises :class:`SchemaVersionError` if a step is missing or the mission is newer."""
        if from_version > self.version:
            raise SchemaVersionError(
                f"the mission has schema version {from_version}, newer than this lsg-db's "
                f"{self.version}: upgrade lsg-db to open it"
            )
        steps = []
        for v in range(from_version, self.version):
            path = self.directory / "migrations" / f"v{v}_to_v{v + 1}.cypher"
            if not path.is_file():
                raise SchemaVersionError(
                    f"no migration from schema version {v} to {v + 1} ({path} is missing)"
                )
            steps.append((v + 1, split_statements(path.read_text(encoding="utf-8"))))
        return steps


@functools.cache
def _load(directory: Path) -> Schema:
    text = (directory / "lsg.cypher").read_text(encoding="utf-8")
    m = _VERSION_LINE.search(text)
    if not m:
        raise SchemaVersionError(
            f"{directory / 'lsg.cypher'} lacks its '// lsg-db schema, version N.' line"
        )
    migrations = directory / "migrations"
    if migrations.is_dir():
        for path in migrations.iterdir():
            mm = _MIGRATION.match(path.name)
            if path.suffix == ".cypher" and (not mm or int(mm.group(2)) != int(mm.group(1)) + 1):
                raise SchemaVersionError(
                    f"migration file {path.name} does not follow v<N>_to_v<N+1>.cypher"
                )
    return Schema(directory, int(m.group(1)), tuple(split_statements(text)))


def default_schema() -> Schema:
    """The schema this lsg-db writes."""
    return Schema.load(SCHEMA_DIR)
