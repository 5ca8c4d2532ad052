"""``lsg mission run``, ``lsg mission resume`` and ``lsg sim truth``: the FLIE mission end to end
in the simulator or over the Spot SDK (``--spot``), and the scenario's ground truth to score it."""

from __future__ import annotations

import argparse
import json
import re
import signal
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

__all__ = ["LOCALISERS", "ROBOTS", "MissionRun", "geometry_ports", "register",
           "resolve_localiser", "validate_statements"]

#: ``--robot`` choices: the ground robot (Spot-sized, one level) and a multirotor.
ROBOTS: tuple[str, ...] = ("spot", "uav")
SEGMENTERS: tuple[str, ...] = ("gt", "learned")
#: ``--localiser`` choices: Open3D boxes when the vision extra is there (auto), or either.
LOCALISERS: tuple[str, ...] = ("auto", "open3d", "centroid")
NOISES: tuple[str, ...] = ("default", "none")
_CAMERA = (320, 240)
_LIDAR_RES_DEG = 2.0
_LIDAR_RANGE = 40.0


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg mission run|resume`` and ``lsg sim truth``."""
    mission = commands.add_parser(
        "mission", help="run the FLIE inspection mission in the simulator, or resume one",
        description="Explore an unknown scenario, find and inspect its targets, build the LSG, "
                    "return to base and drive the operator's statements.")
    sub = mission.add_subparsers(title="commands", dest="mission_command", metavar="COMMAND")
    mission.set_defaults(handler=lambda args: _usage(mission))
    run = sub.add_parser("run", help="run a mission from the start",
                         description="Run a mission in SCENARIO (the simulator), or on the "
                                     "Spot at --spot through the Spot SDK, writing it to --out.")
    run.add_argument("scenario", metavar="SCENARIO", nargs="?", default=None,
                     help="small-city, campus-two-cars, random[:SEED[:N[:EXTENT]]] or "
                          "showroom[:car|truck|house]; with --spot: leave out (the scenario "
                          "is whatever the robot is in)")
    run.add_argument("--out", required=True, type=Path, metavar="DIR",
                     help="mission directory to create (must not hold a mission)")
    run.add_argument("--seed", type=int, default=0, help="scenario and noise seed (default 0)")
    run.add_argument("--robot", choices=ROBOTS, default="spot",
                     help="spot: ground robot, one level; uav: multirotor, climbs levels")
    run.add_argument("--segmenter", choices=SEGMENTERS, default="learned",
                     help="learned (default): the shipped trained model (vision extra); gt: "
                          "the renderer's segmentation with a noise model")
    run.add_argument("--localiser", choices=LOCALISERS, default="auto",
                     help="where targets are, from their masked depth: open3d (outlier "
                          "removal, DBSCAN, a box; vision extra; also writes each inspected "
                          "target's TSDF mesh to DIR/meshes/), centroid (the surface centroid, "
                          "no meshes), auto (default: open3d when the vision extra is "
                          "installed)")
    run.add_argument("--noise", choices=NOISES, default="default",
                     help="noise of the gt segmenter: default (10%% misses, YOLO-like "
                          "confidences) or none")
    run.add_argument("--then", action="append", default=[], metavar="STATEMENT",
                     help="operator statement to drive after the return to base (repeatable), "
                          "e.g. 'visit front-bumper-1 in Level-0 of car-1'")
    _spot_arguments(run)
    _rerun_argument(run)
    run.add_argument("--json", action="store_true",
                     help="print one JSON summary object as the last line of stdout")
    run.set_defaults(handler=_run)
    resume = sub.add_parser("resume", help="finish an interrupted mission",
                            description="Continue a mission interrupted at any point (kill, "
                                        "Ctrl-C, power loss) from its store and finish it.")
    resume.add_argument("dir", type=Path, metavar="DIR", help="the mission directory")
    resume.add_argument("--spot", default=None, metavar="HOST:PORT",
                        help="a mission run over Spot: the robot's address if it changed")
    resume.add_argument("--spot-ca", default=None, type=Path, metavar="CA.pem",
                        help="a mission run over Spot: its CA certificate if it changed")
    _rerun_argument(resume)
    resume.add_argument("--json", action="store_true",
                        help="print one JSON summary object as the last line of stdout")
    resume.set_defaults(handler=_resume)
    truth = groups["sim"].add_parser(
        "truth", help="print a scenario's ground truth (targets, parts, positions)",
        description="The scenario's targets and their parts, to score a mission.")
    truth.add_argument("scenario", metavar="SCENARIO", help="scenario name (see lsg mission run)")
    truth.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    truth.add_argument("--json", action="store_true", help="print JSON (the only format)")
    truth.set_defaults(handler=_truth)


def _spot_arguments(run: argparse.ArgumentParser) -> None:
    run.add_argument("--spot", default=None, metavar="HOST:PORT",
                     help="run on this Spot through the Spot SDK (spot extra); log-in from "
                          "BOSDYN_CLIENT_USERNAME / BOSDYN_CLIENT_PASSWORD")
    run.add_argument("--spot-ca", default=None, type=Path, metavar="CA.pem",
                     help="CA certificate of --spot (`lsg sim spot-server` prints it; default: "
                          "the SDK's Boston Dynamics robot CA)")


def _rerun_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rerun", type=Path, default=None, metavar="FILE.rrd",
                        help="when the mission finishes, write its Rerun recording there "
                             "(as `lsg viz`; viz extra); checked before the robot moves")


def _with_recording(args: argparse.Namespace, out: Path, drive: Any) -> int:
    """Check ``--rerun`` before anything runs, drive the mission, then record it."""
    if args.rerun is None:
        return int(drive())
    from adapters.viz import check_recording_path, record_mission
    from lsg_db import MissionStore

    path = check_recording_path(args.rerun)
    code = int(drive())
    if code == 0:
        with MissionStore.open(out, read_only=True, engine=getattr(args, "engine", None)) as st:
            record_mission(st, path)
        print(f"lsg: recorded the mission to {path}", file=sys.stderr)
    return code


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help(sys.stderr)
    return 2


# ----------------------------------------------------------------------------- validation
_TARGET_NAME = re.compile(r"^(?:target-[a-z]-)?([a-z]+)-\d+$", re.IGNORECASE)
_PART_NAME = re.compile(r"^([a-z]+(?:-[a-z]+)*)-\d+$", re.IGNORECASE)


def validate_statements(statements: Sequence[str], *, target_classes: Sequence[str],
                        part_classes: Sequence[str]) -> None:
    """Check operator statements before the robot moves: each must parse, be a navigation
    statement, and name only what a mission of these classes can hold.

    Raises
    ------
    dsl.QueryError
        A statement does not parse.
    lsg_db.ValidationError
        A statement is a question, or names a class no target or part has.
    """
    import dsl
    from lsg_db import ValidationError

    for text in statements:
        statement = dsl.parse(text)
        if not isinstance(statement, (dsl.Visit, dsl.GoTo, dsl.Inspect, dsl.ReturnToBase)):
            raise ValidationError(f"--then {text!r} is not a navigation statement (visit, go "
                                  "to, inspect, return to base)")
        ref = getattr(statement, "ref", None)
        if ref is None:
            continue
        for node, role in ((ref.subject, "subject"), (ref.level, "level"),
                           (ref.target, "target")):
            names = [node] if isinstance(node, dsl.Name) else (
                list(node.parts) if isinstance(node, dsl.Path) else [])
            for name in names:
                word = name.text
                if re.fullmatch(r"level-\d+|pose-\d+|base|agent", word, re.IGNORECASE):
                    continue
                m = _TARGET_NAME.match(word)
                if m and m.group(1).lower() in target_classes:
                    continue
                m = _PART_NAME.match(word)
                if m and m.group(1).lower() in part_classes and role == "subject":
                    continue
                raise ValidationError(
                    f"--then {text!r} names {word!r}, which no mission can hold: targets are "
                    f"{'/'.join(target_classes)}-<k>, levels Level-<k>, features "
                    "<part>-<k> with a part class such as front-bumper")


# ----------------------------------------------------------------------------- running
class MissionRun:
    """A mission in the simulator: the robot, the segmenter, the store and the loop."""

    def __init__(self, params: Mapping[str, Any], store: Any, *, resume: bool,
                 opened: tuple[Any, Any] | None = None) -> None:
        from adapters.segmenters import PART_CLASSES, GroundTruthSegmenter, NoiseModel
        from adapters.sim_robot import SimRobot
        from planner.mission import MissionConfig, MissionLoop
        from sim import CameraModel, LidarModel, RobotKind

        self.params = dict(params)
        kind = RobotKind.GROUND if params["robot"] == "spot" else RobotKind.MULTIROTOR
        self.robot: Any
        if params.get("spot") is not None:
            config = spot_config()
            if opened is None:
                expect = (params["scenario"], params["seed"])
                self.robot, self.world, _ = open_spot(params, store.path, config,
                                                      expect=expect)
            else:
                self.robot, self.world = opened
        else:
            self.robot = SimRobot.launch(
                params["scenario"], kind=kind, seed=int(params["seed"]),
                camera=CameraModel.d455(*_CAMERA),
                lidar=LidarModel(horizontal_resolution_deg=_LIDAR_RES_DEG,
                                 max_range=_LIDAR_RANGE))
            self.world = self.robot.world
            config = MissionConfig(part_classes=PART_CLASSES,
                                   flying=kind is RobotKind.MULTIROTOR,
                                   robot_radius=self.robot.spec.radius)
        noise = NoiseModel.typical() if params["noise"] == "default" else NoiseModel()
        seed = int(params["seed"]) if params.get("seed") is not None else 0
        segmenter: Any
        if params["segmenter"] == "learned":
            from adapters.vision import LearnedSegmenter

            segmenter = LearnedSegmenter()  # the shipped checkpoint, checked on load
        else:
            segmenter = GroundTruthSegmenter(self.world, noise=noise, seed=seed)
        self.store = store
        statements = tuple(params.get("then", ()))
        localiser, mesher = geometry_ports(str(params.get("localiser", "centroid")), store,
                                           config)
        if resume:
            from planner.mission import sweep_meshes

            sweep_meshes(store)  # a mesh written but not named before the interruption
            self.loop = MissionLoop.resume(store, self.robot, segmenter, config=config,
                                           statements=statements, localiser=localiser,
                                           mesher=mesher)
        else:
            self.loop = MissionLoop(store, self.robot, segmenter, config=config,
                                    statements=statements, localiser=localiser, mesher=mesher)

    def close(self) -> None:
        try:
            self.robot.close()
            if self.world is not getattr(self.robot, "world", None):
                self.world.close()
        finally:
            self.store.close()


def resolve_localiser(choice: str) -> str:
    """``open3d`` or ``centroid`` for a ``--localiser`` choice: ``auto`` is open3d when the
    vision extra is installed; an explicit ``open3d`` without it is a
    :class:`lsg_db.MissingExtraError` naming the install."""
    if choice not in LOCALISERS:
        from lsg_db import ValidationError

        raise ValidationError(f"--localiser must be one of {', '.join(LOCALISERS)}, got "
                              f"{choice!r}")
    if choice == "centroid":
        return choice
    import importlib.util

    have = all(importlib.util.find_spec(m) is not None for m in ("open3d", "cv2"))
    if choice == "auto":
        return "open3d" if have else "centroid"
    from adapters.vision import require_vision

    require_vision("open3d", "cv2")
    return "open3d"


def geometry_ports(localiser: str, store: Any, config: Any) -> tuple[Any, Any]:
    """The mission's localiser and mesher for a resolved ``--localiser`` (``open3d``: Open3D
    boxes and a TSDF mesh of every inspected target; ``centroid``: the surface centroid, no
    meshes)."""
    from planner.mission import CentroidLocaliser

    if localiser != "open3d":
        return CentroidLocaliser(surface_offset=config.surface_offset), None
    from adapters.vision import Open3DLocaliser, TargetMesher

    return Open3DLocaliser(), TargetMesher(store)


def spot_config() -> Any:
    """The mission's settings on a Spot (a ground robot of Spot's radius)."""
    from adapters.segmenters import PART_CLASSES
    from planner.mission import MissionConfig
    from sim import RobotSpec

    return MissionConfig(part_classes=PART_CLASSES, flying=False,
                         robot_radius=RobotSpec.spot().radius)


def open_spot(params: Mapping[str, Any], root: Path, config: Any, *,
              expect: tuple[str, int | None] | None = None
              ) -> tuple[Any, Any, tuple[str, int | None]]:
    """Connect to the Spot of ``params`` (log in, lease, stand) and build its scenario's world,
    not rendered, for the gt segmenter's id -> part tables.

    A simulated Spot names its scenario and seed in its ``RobotId`` nickname; the client
    builds the same scenario, so its pybullet ids are the server's (the segmentation source
    sends ids, not parts). Returns the mission robot, the world and (scenario, seed).
    """
    from adapters.spot import (
        LIDAR_SOURCE,
        SEGMENTATION_SOURCE,
        MissionSpot,
        SpotRobot,
        parse_nickname,
    )
    from lsg_db import ValidationError
    from planner.mission import ScanLog
    from sim import World, scenario

    spot = SpotRobot.connect(str(params["spot"]), ca=params.get("spot_ca"),
                             segmentation_source=SEGMENTATION_SOURCE,
                             point_cloud_source=LIDAR_SOURCE)
    try:
        nick = parse_nickname(str(spot.robot_id.nickname))
        if nick is None:
            raise ValidationError(
                f"--spot {params['spot']}: {spot.robot_id.nickname!r} is not a simulated Spot; "
                "--segmenter gt needs the simulator's segmentation (the learned segmenter "
                "for a real Spot is not wired into this build yet)")
        if expect is not None and nick != tuple(expect):
            raise ValidationError(
                f"--spot {params['spot']} plays {nick[0]} seed {nick[1]}, but this mission ran "
                f"in {expect[0]} seed {expect[1]}")
        world = World(scenario(nick[0], seed=nick[1]))
    except BaseException:
        spot.close()
        raise
    robot = MissionSpot(spot, scans=ScanLog(root, max_range=config.vp_max_range),
                        voxel=config.vp_voxel, risk=config.vp_risk)
    return robot, world, nick


def _require_learned_model() -> None:
    """Before the robot moves: the vision extra is installed and the shipped model loads."""
    from adapters.vision import load_model

    load_model()


def _open_run(args: argparse.Namespace) -> tuple[MissionRun, float]:
    from adapters.segmenters import PART_CLASSES
    from lsg_db import MissionExistsError, MissionStore
    from sim import scenario

    if args.spot is not None:
        return _open_spot_run(args)
    if args.scenario is None:
        from lsg_db import ValidationError

        raise ValidationError("lsg mission run: give a SCENARIO (the simulator) or --spot "
                              "HOST:PORT (a Spot)")
    scenario(args.scenario, seed=args.seed)  # unknown scenario: an error before anything
    validate_statements(args.then, target_classes=("car", "truck", "house"),
                        part_classes=PART_CLASSES)
    if args.segmenter == "learned":
        _require_learned_model()
    localiser = resolve_localiser(args.localiser)
    out: Path = args.out
    if (out / "mission.json").exists():
        raise MissionExistsError(f"{out} already holds a mission; choose another --out or "
                                 f"`lsg mission resume {out}`")
    params = {"scenario": args.scenario, "seed": args.seed, "robot": args.robot,
              "segmenter": args.segmenter, "noise": args.noise, "then": list(args.then),
              "camera": list(_CAMERA), "lidar_deg": _LIDAR_RES_DEG, "localiser": localiser}
    store = MissionStore.create(out, scenario=args.scenario, params={"mission": params},
                                engine=getattr(args, "engine", None))
    try:
        return MissionRun(params, store, resume=False), time.perf_counter()
    except BaseException:
        store.close()
        raise


def _open_spot_run(args: argparse.Namespace) -> tuple[MissionRun, float]:
    """``lsg mission run --spot``: connect (log-in, lease, stand) before creating the store,
    so that a refused connection writes nothing."""
    from adapters.segmenters import PART_CLASSES
    from adapters.spot import parse_address
    from lsg_db import MissionExistsError, MissionStore, ValidationError

    if args.scenario is not None:
        raise ValidationError(f"lsg mission run --spot: leave out SCENARIO "
                              f"({args.scenario!r}); the scenario is whatever the robot is in")
    if args.robot != "spot":
        raise ValidationError(f"--robot {args.robot} cannot run over --spot (a ground robot)")
    if args.segmenter == "learned":
        _require_learned_model()
    localiser = resolve_localiser(args.localiser)
    parse_address(args.spot)
    validate_statements(args.then, target_classes=("car", "truck", "house"),
                        part_classes=PART_CLASSES)
    out: Path = args.out
    if (out / "mission.json").exists():
        raise MissionExistsError(f"{out} already holds a mission; choose another --out or "
                                 f"`lsg mission resume {out}`")
    ca = str(Path(args.spot_ca).resolve()) if args.spot_ca is not None else None
    params: dict[str, Any] = {
        "scenario": None, "seed": None, "robot": "spot", "segmenter": args.segmenter,
        "noise": args.noise, "then": list(args.then), "spot": args.spot, "spot_ca": ca,
        "localiser": localiser}
    robot, world, (params["scenario"], params["seed"]) = open_spot(params, out, spot_config())
    try:
        store = MissionStore.create(out, scenario=params["scenario"],
                                    params={"mission": params},
                                    engine=getattr(args, "engine", None))
    except BaseException:
        robot.close()
        world.close()
        raise
    try:
        return MissionRun(params, store, resume=False, opened=(robot, world)), \
            time.perf_counter()
    except BaseException:
        robot.close()
        world.close()
        store.close()
        raise


def _run(args: argparse.Namespace) -> int:
    def drive() -> int:
        run, start = _open_run(args)
        return _drive(run, start, args, Path(args.out))

    return _with_recording(args, Path(args.out), drive)


def _resume(args: argparse.Namespace) -> int:
    return _with_recording(args, Path(args.dir), lambda: _resume_mission(args))


def _resume_mission(args: argparse.Namespace) -> int:
    from lsg_db import MissionStore, ValidationError

    store = MissionStore.open(args.dir, engine=getattr(args, "engine", None))
    try:
        params = store.manifest.params.get("mission")
        if not isinstance(params, dict):
            raise ValidationError(f"{args.dir} is not a mission written by `lsg mission run` "
                                  "(its manifest has no mission parameters)")
        if getattr(args, "spot", None) is not None or getattr(args, "spot_ca", None) is not None:
            if params.get("spot") is None:
                raise ValidationError(f"{args.dir} was not run over --spot; resume it without "
                                      "--spot / --spot-ca")
            params = dict(params)
            if args.spot is not None:
                params["spot"] = args.spot
            if args.spot_ca is not None:
                params["spot_ca"] = str(Path(args.spot_ca).resolve())
        run = MissionRun(params, store, resume=True)
    except BaseException:
        store.close()
        raise
    return _drive(run, time.perf_counter(), args, Path(args.dir))


def _drive(run: MissionRun, start: float, args: argparse.Namespace, out: Path) -> int:
    from adapters._progress import Progress

    stop = {"flag": False}

    def on_sigint(signum: int, frame: FrameType | None) -> None:
        stop["flag"] = True

    previous = signal.signal(signal.SIGINT, on_sigint)
    progress = Progress(run.store, stream=sys.stderr)
    try:
        finished = _run_loop(run, lambda: stop["flag"], progress, out)
        progress.close()
        if not finished:
            print(f"lsg: stopped between frames; continue with: lsg mission resume {out}",
                  file=sys.stderr)
            return 130
        report = summary_json(run, wall_s=time.perf_counter() - start)
        if args.json:
            print(json.dumps(report))
        else:
            from adapters._mission_report import format_summary

            print(format_summary(report))
        return 0
    finally:
        signal.signal(signal.SIGINT, previous)
        progress.close()
        run.close()


def _run_loop(run: MissionRun, should_stop: Any, progress: Any, out: Path) -> bool:
    """Run the loop; a Spot that went away or E-Stopped stops the mission between frames
    (a step commits at its end, so the store holds every step before it)."""
    if run.params.get("spot") is None:
        return bool(run.loop.run(should_stop=should_stop, on_step=progress.update))
    from adapters.spot import (
        SpotConnectionError,
        SpotEstopError,
        SpotLeaseError,
        SpotPowerError,
        SpotTimeoutError,
    )

    try:
        return bool(run.loop.run(should_stop=should_stop, on_step=progress.update))
    except (SpotConnectionError, SpotTimeoutError) as exc:
        raise type(exc)(f"{exc}; the mission stopped between frames with every committed "
                        f"step in {out}; once the robot is back: lsg mission resume {out}"
                        ) from exc
    except (SpotEstopError, SpotPowerError, SpotLeaseError) as exc:
        raise type(exc)(f"{exc}; the mission stopped with every committed step in {out}; "
                        f"once that is cleared: lsg mission resume {out}") from exc


# ----------------------------------------------------------------------------- reports
def summary_json(run: MissionRun, *, wall_s: float) -> dict[str, Any]:
    """The ``--json`` object of a finished mission."""
    from adapters._mission_report import findings, score
    from planner.mission import summarise

    loop = run.loop
    summary = summarise(run.store, loop.state, mission_s=loop.mission_time)
    targets = [t.to_json() for t in summary.targets]
    rows = score(run.world.truth, targets)
    return {
        "mission": run.store.mission_id,
        "dir": str(run.store.path),
        "scenario": run.params["scenario"],
        "seed": run.params["seed"],
        "robot": run.params["robot"],
        "wall_s": wall_s,
        "mission_s": summary.mission_s,
        "frames": summary.frames,
        "targets": targets,
        "queries": [{k: q[k] for k in ("statement", "terminal", "length", "reached",
                                       "table_row")} for q in summary.queries],
        "travels": list(summary.travels),
        "score": rows,
        **findings(run.world.truth, targets, rows),
        "meshes": {t["id"]: t["mesh"] for t in targets if t["status"] == "inspected"},
        "phases_s": dict(loop.timer.phases),
        "costs_s": dict(loop.timer.costs),
        **_spot_json(run),
    }


def _spot_json(run: MissionRun) -> dict[str, Any]:
    """Over ``--spot``: the robot, and the walk back to the last committed pose of a resume."""
    if run.params.get("spot") is None:
        return {}
    return {"spot": {"address": run.params["spot"],
                     "nickname": str(run.robot.spot.robot_id.nickname),
                     "walked_back": run.robot.walked_back}}


def _truth(args: argparse.Namespace) -> int:
    from sim import scenario

    sc = scenario(args.scenario, seed=args.seed)
    data = {"scenario": sc.name, "seed": args.seed, "targets": [
        {"label": t.label, "class": t.cls.value, "position": list(t.position), "yaw": t.yaw,
         "parts": [{"name": p.name, "class": p.cls.value, "position": list(p.centre)}
                   for p in t.parts]}
        for t in sc.ground_truth()]}
    print(json.dumps(data))
    return 0
