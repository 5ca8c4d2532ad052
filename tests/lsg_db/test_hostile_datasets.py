"""A table-driven generator of hostile Parquet datasets: every case is refused with one clear
error (an ``LSGError``, which ``lsg import`` prints as one line), writes nothing outside the
target directory, and leaves the target directory absent (or, when it existed empty, empty).

Each case is one edit of a valid export of the two-car mission (with images embedded or as
files), made as an attacker would: with pyarrow and the file system, never through lsg-db.
The categories are the issue's: paths, links, types, sizes, duplicates, dangling references,
control characters, other schema versions, files that are not what they claim to be, and the
targets' mesh files (``meshes/``: missing, links, escaping paths, files no target names).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from lsg_db import (
    LSGError,
    MissionEvent,
    MissionStore,
    Phase,
    export_parquet,
    import_parquet,
    verify_mission,
)

Edit = Callable[[Path, Path], None]  # (dataset, a folder outside it an attack may aim at)


def _part(dataset: Path, folder: str) -> Path:
    return next((dataset / folder).glob("mission_id=*/part-0.parquet"))


def _table(dataset: Path, folder: str) -> pa.Table:
    return pq.read_table(_part(dataset, folder))


def _save(dataset: Path, folder: str, table: pa.Table) -> None:
    pq.write_table(table, _part(dataset, folder))


def cell(folder: str, column: str, value: object, row: int = 0,
         typ: pa.DataType | None = None) -> Edit:
    """Set one cell (keeping the column's type unless ``typ`` is given)."""
    def edit(dataset: Path, outside: Path) -> None:
        table = _table(dataset, folder)
        values = table.column(column).to_pylist()
        values[row] = value(outside) if callable(value) else value
        field_type = typ or table.schema.field(column).type
        _save(dataset, folder, table.set_column(table.column_names.index(column), column,
                                                pa.array(values, field_type)))
    return edit


def column(folder: str, name: str, values: Callable[[pa.Table], pa.Array] | None) -> Edit:
    """Replace (or, with None, drop) a whole column; a new name adds one."""
    def edit(dataset: Path, outside: Path) -> None:
        table = _table(dataset, folder)
        if values is None:
            table = table.drop_columns([name])
        elif name in table.column_names:
            table = table.set_column(table.column_names.index(name), name, values(table))
        else:
            table = table.append_column(name, values(table))
        _save(dataset, folder, table)
    return edit


def duplicate_row(folder: str, row: int = 0) -> Edit:
    def edit(dataset: Path, outside: Path) -> None:
        table = _table(dataset, folder)
        _save(dataset, folder, pa.concat_tables([table, table.slice(row, 1)]))
    return edit


def add_edge(folder: str, u: str, ut: str, v: str, vt: str, kind: str = "weighted",
             weight: float | None = 1.0) -> Edit:
    def edit(dataset: Path, outside: Path) -> None:
        table = _table(dataset, folder)
        row = {c: None for c in table.column_names} | {
            "from": u, "from_table": ut, "to": v, "to_table": vt, "kind": kind,
            "weight": weight, "t_created": 1.0}
        _save(dataset, folder, pa.concat_tables(
            [table, pa.Table.from_pylist([row], schema=table.schema)]))
    return edit


def manifest(change: Callable[[dict[str, object]], object]) -> Edit:
    """Edit the manifest row's JSON (``change`` edits the dict or returns a replacement)."""
    def edit(dataset: Path, outside: Path) -> None:
        table = _table(dataset, "missions")
        data = json.loads(table.column("manifest")[0].as_py())
        new = change(data)
        text = new if isinstance(new, str) else json.dumps(data if new is None else new)
        _save(dataset, "missions", table.set_column(0, "manifest", pa.array([text])))
    return edit


def metadata(folder: str, key: bytes, value: bytes) -> Edit:
    def edit(dataset: Path, outside: Path) -> None:
        table = _table(dataset, folder)
        _save(dataset, folder, table.replace_schema_metadata(
            {**(table.schema.metadata or {}), key: value}))
    return edit


def replace_file(folder: str, content: bytes | None) -> Edit:
    """The table's file replaced by bytes, by a directory (None), or cut short (b"")."""
    def edit(dataset: Path, outside: Path) -> None:
        part = _part(dataset, folder)
        if content is None:
            part.unlink()
            part.mkdir()
        elif content == b"":
            part.write_bytes(part.read_bytes()[:200])
        else:
            part.write_bytes(content)
    return edit


def remove(folder: str) -> Edit:
    def edit(dataset: Path, outside: Path) -> None:
        shutil.rmtree(_part(dataset, folder).parent)
    return edit


def link(what: str) -> Edit:
    """Replace a part of the dataset by a symbolic link to a copy of it outside."""
    def edit(dataset: Path, outside: Path) -> None:
        if what == "table-folder":
            src = dataset / "target"
        elif what == "partition":
            src = _part(dataset, "target").parent
        elif what == "file":
            src = _part(dataset, "target")
        else:
            src = next((dataset / "images").glob("mission_id=*"))
        copy = outside / f"linked-{src.name}"
        shutil.move(src, copy)
        os.symlink(copy, src)
    return edit


def image_link(target: str) -> Edit:
    """A plain dataset's image file replaced by a link (to a secret outside, or to /etc)."""
    def edit(dataset: Path, outside: Path) -> None:
        image = next((dataset / "images").rglob("car-0.png"))
        image.unlink()
        secret = outside / "secret.txt"
        secret.write_text("private")
        os.symlink(secret if target == "file" else Path("/etc"), image)
    return edit


def stray_file(rel: str, content: bytes = b"x") -> Edit:
    def edit(dataset: Path, outside: Path) -> None:
        images = next((dataset / "images").glob("mission_id=*"))
        (images / rel).parent.mkdir(parents=True, exist_ok=True)
        (images / rel).write_bytes(content)
    return edit


def _meshes(dataset: Path) -> Path:
    return next((dataset / "meshes").glob("mission_id=*"))


def mesh_edit(how: str) -> Edit:
    """An attack on a dataset's mesh files (the meshes dataset: car-0 and car-1 have one)."""
    def edit(dataset: Path, outside: Path) -> None:
        folder = _meshes(dataset)
        mesh = folder / "car-0.ply"
        if how == "missing":
            mesh.unlink()
        elif how == "link-file":
            secret = outside / "secret.ply"
            secret.write_bytes(PLY)
            mesh.unlink()
            os.symlink(secret, mesh)
        elif how == "link-partition":
            copy = outside / "linked-meshes"
            shutil.move(folder, copy)
            os.symlink(copy, folder)
        elif how == "link-dir":
            (folder / "sub").symlink_to(outside, target_is_directory=True)
        elif how == "directory":
            mesh.unlink()
            mesh.mkdir()
        elif how == "fifo":
            mesh.unlink()
            os.mkfifo(mesh)
        elif how == "extra":
            (folder / "car-9.ply").write_bytes(PLY)
        elif how == "extra-nested":
            (folder / "x").mkdir()
            (folder / "x" / "car-0.ply").write_bytes(PLY)
        elif how == "extra-escape-name":
            (folder / "car-\x1b[2J.ply").write_bytes(PLY)
        elif how == "extra-not-ply":
            (folder / "notes.txt").write_bytes(b"x")
        elif how == "folder-is-file":
            shutil.rmtree(folder)
            folder.write_bytes(PLY)
        else:
            raise AssertionError(how)
    return edit


def _s(table: pa.Table, value: object, typ: pa.DataType) -> pa.Array:
    return pa.array([value] * table.num_rows, typ)


E = "embedded"  # the dataset kinds a case applies to
P = "plain"
M = "meshes"  # plain, and car-0 and car-1 have mesh files
#: (name, dataset kind, edit). Every one must be refused.
CASES: list[tuple[str, str, Edit]] = [
    # paths
    ("image-absolute", E, cell("target", "image", lambda o: str(o / "victim.png"))),
    ("image-dotdot", E, cell("target", "image", "images/../../victim.png")),
    ("image-dot", E, cell("pose", "image", "images/./car-0.png")),
    ("image-outside-images", E, cell("target", "image", "scans/car-0.png")),
    ("image-backslash", E, cell("target", "image", "images\\..\\..\\victim.png")),
    ("image-nul", E, cell("target", "image", "images/car-0.png\x00.txt")),
    ("image-empty-part", E, cell("target", "image", "images//car-0.png")),
    ("image-huge", E, cell("target", "image", "images/" + "a" * 5000)),
    ("image-bytes-no-path", E, cell("target", "image", None)),
    ("plain-image-absolute", P, cell("target", "image", "/etc/passwd")),
    ("plain-stray-escape-name", P, stray_file("car-\x1b[2J.png")),
    ("plain-stray-newline-name", P, stray_file("car-0/x\n.png")),
    # links
    ("link-table-folder", E, link("table-folder")),
    ("link-partition", E, link("partition")),
    ("link-file", E, link("file")),
    ("link-images-partition", P, link("images")),
    ("link-image-file", P, image_link("file")),
    ("link-image-dir", P, image_link("dir")),
    # types
    ("position-string", E, column("target", "position", lambda t: _s(t, "here", pa.string()))),
    ("position-short", E, column("target", "position",
                                 lambda t: _s(t, [1.0, 2.0], pa.list_(pa.float64())))),
    ("position-nan", E, cell("level", "position", [float("nan"), 0.0, 0.0])),
    ("position-inf", E, cell("feature", "position", [float("inf"), 0.0, 0.0])),
    ("position-null", E, cell("target", "position", None)),
    ("quaternion-zero", E, cell("pose", "pose", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])),
    ("quaternion-long", E, cell("pose", "pose", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 5.0])),
    ("agent-quaternion-zero", E, cell("agent", "pose", [0.0] * 7)),
    ("t-created-string", E, column("level", "t_created", lambda t: _s(t, "soon", pa.string()))),
    ("t-created-nan", E, cell("pose", "t_created", float("nan"))),
    ("t-removed-before-created", E, cell("target", "t_removed", -5.0)),
    ("confidence-high", E, cell("target", "confidence", 2.0)),
    ("confidence-string", E, column("target", "confidence",
                                    lambda t: _s(t, "sure", pa.string()))),
    ("status-unknown", E, cell("target", "status", "exploded")),
    ("id-integer", E, column("level", "id", lambda t: pa.array(range(t.num_rows)))),
    ("label-missing", E, column("level", "label", None)),
    ("parent-missing", E, column("pose", "parent", None)),
    ("unknown-column", E, column("target", "payload", lambda t: _s(t, "x", pa.string()))),
    ("edge-kind-unknown", E, cell("pose_edge", "kind", "teleport")),
    ("edge-weight-negative", E, cell("pose_edge", "weight", -1.0)),
    ("edge-weight-string", E, column("pose_edge", "weight",
                                     lambda t: _s(t, "far", pa.string()))),
    ("edge-symbolic-weighted", E, cell("level_edge", "weight", 3.0)),
    ("image-bytes-not-binary", E, column("target", "image_png",
                                         lambda t: _s(t, 12, pa.int64()))),
    ("event-phase-unknown", E, cell("missionevent", "phase", "dance")),
    ("event-detail-not-json", E, cell("missionevent", "detail", "{not json")),
    # sizes
    ("label-long", E, cell("feature", "label", "x" * 100_000)),
    ("class-long", E, cell("target", "class", "c" * 2000)),
    ("detail-huge", E, cell("missionevent", "detail", json.dumps({"x": "y" * (2 << 20)}))),
    # duplicates
    ("duplicate-target", E, duplicate_row("target")),
    ("duplicate-pose", E, duplicate_row("pose", 3)),
    ("duplicate-agent", E, duplicate_row("agent")),
    ("duplicate-image-path", E, cell("pose", "image", "images/car-0.png")),
    ("duplicate-edge", E, duplicate_row("pose_edge")),
    ("duplicate-event", E, duplicate_row("missionevent")),
    # dangling references
    ("parent-dangling", E, cell("pose", "parent", "car-9/Level-0", row=0)),
    ("edge-to-missing-node", E, add_edge("pose_edge", "car-0/Level-0/pose-0", "Pose",
                                         "car-0/Level-0/pose-999", "Pose")),
    ("edge-across-graphs", E, add_edge("pose_edge", "car-0/Level-0/pose-0", "Pose",
                                       "car-1/Level-0/pose-0", "Pose")),
    ("edge-across-layers", E, add_edge("pose_edge", "spot", "Agent", "car-0/Level-0/pose-0",
                                       "Pose")),
    ("edge-table-lie", E, add_edge("target_edge", "car-0", "Pose", "car-1", "Pose",
                                   kind="traversal")),
    ("event-target-dangling", E, cell("missionevent", "target", "car-42")),
    # control characters
    ("label-escape", E, cell("target", "label", "car-\x1b]0;pwned\x07")),
    ("label-c1", E, cell("level", "label", "Level-\x9b0")),
    ("label-del", E, cell("feature", "label", "hood\x7f")),
    ("label-dotdot", E, cell("level", "label", "..")),
    ("id-nul", E, cell("feature", "id", "car-0/Level-0/pose-0/\x00")),
    ("class-escape", E, cell("feature", "class", "hood\x1b[2J")),
    ("reason-bell", E, cell("target", "removed_reason", "gone\x07")),
    ("event-kind-escape", E, cell("missionevent", "kind", "register\x1b[31m")),
    ("scenario-escape", E, manifest(lambda m: m.update(scenario="city\x1b[2J"))),
    # other schema versions, manifests
    ("manifest-future-schema", E, manifest(lambda m: m.update(schema_version=99))),
    ("manifest-schema-string", E, manifest(lambda m: m.update(schema_version="2"))),
    ("file-future-schema", E, metadata("pose", b"lsg_db.schema_version", b"99")),
    ("manifest-list", E, manifest(lambda m: [1, 2, 3])),
    ("manifest-not-json", E, manifest(lambda m: "{nope")),
    ("manifest-id-escape", E, manifest(lambda m: m.update(mission_id="x/../../ESCAPED"))),
    ("manifest-id-other", E, manifest(lambda m: m.update(mission_id="20200101T000000-0000"))),
    ("manifest-params-list", E, manifest(lambda m: m.update(params=[1]))),
    # files that are not what they claim to be
    ("table-not-parquet", E, replace_file("level", b"PAR1 not really")),
    ("table-cut-short", E, replace_file("pose", b"")),
    ("table-is-directory", E, replace_file("feature", None)),
    ("table-missing", E, remove("level")),
    ("edges-missing", E, remove("pose_edge")),
    ("manifest-missing", E, remove("missions")),
    # mesh files
    ("mesh-missing", M, mesh_edit("missing")),
    ("mesh-named-none-exported", P, cell("target", "mesh", "meshes/car-0.ply")),
    ("mesh-link-file", M, mesh_edit("link-file")),
    ("mesh-link-partition", M, mesh_edit("link-partition")),
    ("mesh-link-dir", M, mesh_edit("link-dir")),
    ("mesh-is-directory", M, mesh_edit("directory")),
    ("mesh-is-fifo", M, mesh_edit("fifo")),
    ("mesh-folder-is-file", M, mesh_edit("folder-is-file")),
    ("mesh-extra-file", M, mesh_edit("extra")),
    ("mesh-extra-nested", M, mesh_edit("extra-nested")),
    ("mesh-extra-escape-name", M, mesh_edit("extra-escape-name")),
    ("mesh-extra-not-ply", M, mesh_edit("extra-not-ply")),
    ("mesh-path-dotdot", M, cell("target", "mesh", "meshes/../../victim.ply")),
    ("mesh-path-absolute", M, cell("target", "mesh", lambda o: str(o / "victim.ply"))),
    ("mesh-path-outside-meshes", M, cell("target", "mesh", "images/car-0.ply")),
    ("mesh-path-not-ply", M, cell("target", "mesh", "meshes/car-0.png")),
    ("mesh-shared", M, cell("target", "mesh", "meshes/car-0.ply", row=1)),
]



def ply(name: str) -> bytes:
    """A small valid binary PLY (one triangle) as a mesher writes them, named in a comment."""
    return (f"ply\nformat binary_little_endian 1.0\ncomment {name}\nelement vertex 3\n"
            "property float x\nproperty float y\nproperty float z\nelement face 1\n"
            "property list uchar int vertex_indices\nend_header\n").encode() + bytes.fromhex(
        "000000000000000000000000" "0000803f0000000000000000" "000000000000803f00000000"
        "03" "00000000" "01000000" "02000000")


PLY = ply("stray")


@pytest.fixture(scope="module")
def datasets(tmp_path_factory: pytest.TempPathFactory, two_car_path: Path) -> dict[str, Path]:
    """The two-car mission with two mission events, exported both ways; and with meshes named
    by car-0 and car-1, exported plain."""
    root = tmp_path_factory.mktemp("datasets")
    shutil.copytree(two_car_path, root / "m")
    with MissionStore.open(root / "m") as store:
        with store.transaction(t=store.t_last + 1) as tx:
            tx.add(MissionEvent(Phase.OPERATOR, "query", target="car-0", detail={"q": "x"}))
            tx.add(MissionEvent(Phase.RETURN_TO_BASE, "arrive"))
        export_parquet(store, root / E, embed_images=True)
        export_parquet(store, root / P)
    shutil.copytree(root / "m", root / "mm")
    (root / "mm" / "meshes").mkdir()
    with MissionStore.open(root / "mm") as store:
        with store.transaction(t=store.t_last + 1) as tx:
            for car in ("car-0", "car-1"):
                (root / "mm" / "meshes" / f"{car}.ply").write_bytes(ply(car))
                tx.set_mesh(car, f"meshes/{car}.ply")
        export_parquet(store, root / M)
    return {E: root / E, P: root / P, M: root / M}


def _tree(root: Path) -> dict[str, bytes | str]:
    """Every entry under ``root``: file bytes, link targets, directories."""
    found: dict[str, bytes | str] = {}
    for here, dirs, files in os.walk(root, followlinks=False):
        for name in [*dirs, *files]:
            path = Path(here) / name
            rel = str(path.relative_to(root))
            if path.is_symlink():
                found[rel] = f"-> {os.readlink(path)}"
            elif path.is_file():
                found[rel] = path.read_bytes()
            else:
                found[rel] = "dir"
    return found


@pytest.mark.parametrize(("name", "kind", "edit"), CASES, ids=[c[0] for c in CASES])
def test_every_hostile_dataset_is_refused_cleanly(
        name: str, kind: str, edit: Edit, datasets: dict[str, Path], tmp_path: Path) -> None:
    dataset = tmp_path / "ds"
    shutil.copytree(datasets[kind], dataset, symlinks=True)
    outside = tmp_path / "outside"
    outside.mkdir()
    edit(dataset, outside)
    target = tmp_path / "work" / "mission"
    existing = sum(map(ord, name)) % 2 == 1  # half the cases import into an empty directory
    if existing:
        target.mkdir(parents=True)
    before = _tree(tmp_path)
    with pytest.raises(LSGError) as caught:  # anything else is a traceback for the user
        import_parquet(dataset, target).close()
    message = str(caught.value)
    assert "\n" not in message, message
    assert len(message) < 500, f"{name}: the error echoes the input ({len(message)})"
    after = _tree(tmp_path)
    assert after == before, f"{name}: files changed: " + repr(
        sorted(set(after) ^ set(before)) or [k for k in after if after[k] != before.get(k)])
    assert (list(target.iterdir()) == []) if existing else not target.exists()


def test_the_generator_edits_datasets_that_import(datasets: dict[str, Path],
                                                  tmp_path: Path) -> None:
    """The unedited datasets import and verify (so every refusal above is the edit's); the
    meshes come back byte for byte."""
    for kind, dataset in datasets.items():
        import_parquet(dataset, tmp_path / kind).close()
        assert verify_mission(tmp_path / kind) == []
    meshes = tmp_path / M / "meshes"
    assert sorted(os.listdir(meshes)) == ["car-0.ply", "car-1.ply"]
    for car in ("car-0", "car-1"):
        assert (meshes / f"{car}.ply").read_bytes() == ply(car)
    assert not (tmp_path / P / "meshes").exists()
