"""The Cypher schema files: ``schema/lsg.cypher`` and ``schema/migrations/v<N>_to_v<N+1>.cypher``.

They are data, not Python: shipped in the wheel as ``lsg_db/_schema_files`` and read from the
repository's ``schema/`` in a development checkout. Loaded once per directory.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ._errors import SchemaVersionError

if TYPE_CHECKING:
    from ._catalogue import Catalogue

__all__ = ["SCHEMA_DIR", "Schema", "default_schema", "split_statements"]

_VERSION_LINE = re.compile(r"^//\s*lsg-db schema, version (\d+)\.", re.MULTILINE)
_MIGRATION = re.compile(r"^v(\d+)_to_v(\d+)\.cypher$")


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
class Schema:
    """A schema directory: the current DDL and the migration steps to it."""

    directory: Path
    version: int
    statements: tuple[str, ...]

    @classmethod
    def load(cls, directory: Path) -> Schema:
        return _load(Path(directory).resolve())

    @property
    def catalogue(self) -> Catalogue:
        """The typed description of this schema's tables (see :class:`lsg_db.Catalogue`)."""
        from ._catalogue import catalogue_of

        return catalogue_of(self)

    def node_tables(self) -> dict[str, list[tuple[str, str]]]:
        """Node table name -> [(column, type)] as the DDL declares them (from the catalogue)."""
        return {name: [(c.name, c.type) for c in t.columns]
                for name, t in self.catalogue.node_tables.items()}

    def rel_tables(self) -> dict[str, list[tuple[str, str]]]:
        """Relationship table name -> [(column, type)] (properties only; from the catalogue)."""
        return {name: [(c.name, c.type) for c in t.columns]
                for name, t in self.catalogue.rel_tables.items()}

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
