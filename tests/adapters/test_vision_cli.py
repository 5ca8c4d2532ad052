"""``lsg perception dataset|train|eval`` through a parser built with ``register``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

pytest.importorskip("torch", reason="needs the vision extra: pip install 'lsg-db[vision]'")
pytest.importorskip("cv2", reason="needs the vision extra: pip install 'lsg-db[vision]'")

from adapters._cmd_perception import register
from adapters.vision import (
    SHIPPED_MODEL,
    LearnedSegmenter,
    ModelNotFoundError,
    evaluate,
)
from lsg_db import ValidationError

CARD = SHIPPED_MODEL.with_suffix(".json")


def run(argv: list[str]) -> int:
    root = argparse.ArgumentParser(prog="lsg")
    cmds = root.add_subparsers(dest="command", required=True)
    register(cmds, {})
    args = root.parse_args(argv)
    rc: int = args.handler(args)
    return rc


def test_every_argument_has_help() -> None:
    root = argparse.ArgumentParser(prog="lsg")
    cmds = root.add_subparsers(dest="command")
    register(cmds, {})
    top = cmds.choices["perception"]
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == {"dataset", "train", "eval"}
    for name, p in sub.choices.items():
        for a in p._actions:
            if not isinstance(a, argparse._HelpAction):
                assert a.help, f"{name} {a.dest} has no help"


def test_dataset_train_eval(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "data"
    assert run(["perception", "dataset", "--scenario", "showroom:truck", "--seeds", "1",
                "--out", str(data), "--quiet"]) == 0
    manifest = json.loads((data / "dataset.json").read_text())
    assert [(s["scenario"], s["seed"]) for s in manifest["shards"]] == [("showroom:truck", 1)]
    assert manifest["shards"][0]["frames"] >= 20
    model = tmp_path / "m.pt"
    assert run(["perception", "train", str(data), "--out", str(model), "--epochs", "1",
                "--max-steps", "2", "--threads", "1", "--quiet"]) == 0
    assert model.is_file() and (tmp_path / "m.pt.sha256").is_file()
    capsys.readouterr()
    assert run(["perception", "eval", "--model", str(model), "--scenario", "showroom:truck",
                "--seed", "9", "--frames", "2", "--resolution", "160x120", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"miou", "per_class", "frames", "ms_per_frame"} <= set(out)
    assert out["frames"] == 2 and "truck" in out["per_class"]
    assert all(0.0 <= v <= 1.0 for v in out["per_class"].values())


def test_bad_arguments_are_clear(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="seeds"):
        run(["perception", "dataset", "--scenario", "small-city", "--seeds", "9-1",
             "--out", str(tmp_path / "d")])
    assert not (tmp_path / "d").exists()
    with pytest.raises(ValidationError, match="not a perception dataset"):
        run(["perception", "train", str(tmp_path), "--out", str(tmp_path / "m.pt")])
    assert not (tmp_path / "m.pt").exists()
    with pytest.raises(ModelNotFoundError, match="lsg perception train"):
        run(["perception", "eval", "--model", str(tmp_path / "none.pt"), "--scenario",
             "small-city", "--seed", "1"])
    with pytest.raises(ValidationError, match="resolution"):
        run(["perception", "eval", "--scenario", "small-city", "--seed", "1",
             "--resolution", "big"])


@pytest.mark.slow
def test_shipped_checkpoint_evaluation_is_reproduced() -> None:
    card = json.loads(CARD.read_text())
    rec = card["evaluation"]
    ev = evaluate(LearnedSegmenter(threads=2), rec["scenario"], rec["seed"],
                  frames=rec["frames"], width=rec["resolution"][0],
                  height=rec["resolution"][1])
    assert ev.frames == rec["frames"]
    assert abs(ev.miou - rec["miou"]) <= 0.05
    trained_on = {(d["scenario"], d["seed"]) for d in card["training"]["data"]}
    assert (rec["scenario"], rec["seed"]) not in trained_on


def test_errors_through_the_lsg_main(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from adapters._cli import main

    rc = main(["perception", "eval", "--model", str(tmp_path / "gone.pt"), "--scenario",
               "small-city", "--seed", "1", "--json"])
    assert rc == 1
    err = json.loads(capsys.readouterr().out)["error"]
    assert err["type"] == "ModelNotFoundError" and "lsg perception train" in err["message"]


def test_class_weight_argument_is_checked(tmp_path: Path) -> None:
    for bad, why in (("tailgate", "class-weight must look like"),
                     ("tailgate=two", "class-weight must look like"),
                     ("bicycle=2", "bicycle"), ("tailgate=0", "tailgate")):
        with pytest.raises(ValidationError, match=why):
            run(["perception", "train", str(tmp_path), "--out", str(tmp_path / "m.pt"),
                 "--class-weight", bad])
        assert not (tmp_path / "m.pt").exists()
