"""``lsg sim spot-server``: a Spot that the simulator plays, over the real Spot API."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["register", "serve"]


def register(commands: argparse._SubParsersAction,  # type: ignore[type-arg]
             groups: Mapping[str, argparse._SubParsersAction]) -> None:  # type: ignore[type-arg]
    """Add ``spot-server`` to ``lsg sim``."""
    del commands
    p = groups["sim"].add_parser(
        "spot-server",
        help="serve a simulated Spot over the Spot SDK's gRPC API on 127.0.0.1",
        description="Start a gRPC server on 127.0.0.1 that plays a Boston Dynamics Spot in a "
                    "pybullet scenario (RobotId, Auth, Directory, TimeSync, Lease, Estop, Power, "
                    "RobotState, RobotCommand, Image), over TLS with a self-signed CA for "
                    "*.spot.robot. Prints one line 'spot-server listening on 127.0.0.1:PORT "
                    "ca=DIR/ca.pem' and serves until stopped (Ctrl-C or SIGTERM).",
    )
    p.add_argument("scenario", metavar="SCENARIO",
                   help="small-city, campus-two-cars, random[:SEED[:N_TARGETS[:EXTENT]]] or "
                        "showroom[:car|truck|house]")
    p.add_argument("--seed", type=int, default=None, help="scenario seed (default 0)")
    p.add_argument("--port", type=int, default=0,
                   help="TCP port on 127.0.0.1 (default 0: any free port, printed)")
    p.add_argument("--certs", type=Path, default=None, metavar="DIR",
                   help="directory for ca.pem, server.pem and server.key (kept if present; "
                        "default: a new temporary directory)")
    p.add_argument("--username", default="user", help="the account's user name (default user)")
    p.add_argument("--password-env", default=None, metavar="VAR",
                   help="environment variable holding the account's password "
                        "(default: the password is 'password')")
    p.add_argument("--time-scale", type=float, default=1.0, metavar="X",
                   help="walk X times faster than Spot does (default 1)")
    p.add_argument("--camera", default=None, metavar="WxH",
                   help="body camera size in pixels (default 640x480; `lsg mission run` "
                        "renders 320x240)")
    p.set_defaults(handler=serve)


def serve(args: argparse.Namespace) -> int:
    """Run the server until SIGINT/SIGTERM."""
    import tempfile

    from lsg_db import ValidationError
    from sim import SimError

    from .spot import SimSpot, SpotServer, ensure_certificates

    if not 0 <= args.port <= 65535:
        raise ValidationError(f"--port must be in 0..65535, got {args.port}")
    if not args.time_scale > 0:
        raise ValidationError(f"--time-scale must be positive, got {args.time_scale}")
    camera = None
    if args.camera is not None:
        from sim import CameraModel

        w, sep, h = str(args.camera).partition("x")
        if not (sep and w.isdigit() and h.isdigit() and int(w) > 0 and int(h) > 0):
            raise ValidationError(f"--camera {args.camera!r}: expected WIDTHxHEIGHT, e.g. 320x240")
        camera = CameraModel.d455(int(w), int(h))
    password = "password"
    if args.password_env is not None:
        value = os.environ.get(args.password_env)
        if not value:
            raise ValidationError(
                f"--password-env {args.password_env}: that environment variable is not set")
        password = value
    try:
        spot = SimSpot(args.scenario, seed=args.seed, username=args.username,
                       password=password, time_scale=args.time_scale, camera=camera)
    except SimError as exc:  # sim has its own error root; name the argument at fault
        raise ValidationError(f"SCENARIO {args.scenario!r}: {exc}") from exc
    try:
        certs_dir = args.certs if args.certs is not None else Path(
            tempfile.mkdtemp(prefix="lsg-spot-certs-"))
        certs = ensure_certificates(certs_dir)
        server = SpotServer(spot, certs, port=args.port)
    except BaseException:
        spot.close()
        raise
    server.start()

    def _stop(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _stop)
    print(f"spot-server listening on 127.0.0.1:{server.port} ca={certs.ca}", flush=True)
    try:
        server.wait()
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        server.stop()
    return 0


def _main(argv: Sequence[str] | None = None) -> int:
    """``python -m adapters._cmd_spot SCENARIO ...``: the same command without ``lsg``."""
    from lsg_db import LSGError

    parser = argparse.ArgumentParser(prog="lsg")
    commands = parser.add_subparsers(dest="command", required=True)
    sim = commands.add_parser("sim", help="simulator tools")
    register(commands, {"sim": sim.add_subparsers(dest="sim_command", required=True)})
    args = parser.parse_args(["sim", "spot-server", *(sys.argv[1:] if argv is None else argv)])
    try:
        code: int = args.handler(args)
    except LSGError as exc:
        print(f"lsg: error: {exc}", file=sys.stderr)
        return 1
    return code


if __name__ == "__main__":
    sys.exit(_main())
