"""Build the planner's C search kernel (``planner/_csearch.c``) next to its source.

Run by hatchling for every wheel, editable installs included (``pip install -e .``); the
compiling is ``scripts/build_kernel.py``. ``scripts/setup-system.sh`` installs gcc where it is
missing. Where compiling fails the install goes on without the kernel and the planner uses its
scipy and Python searches (``planner._native.native_kernel()`` is then None); the tests'
command sets ``LSG_REQUIRE_NATIVE=1``, so a build that lost the kernel does not pass unnoticed.
"""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface


class CustomBuildHook(BuildHookInterface):  # type: ignore[type-arg]
    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if self.target_name != "wheel":
            return
        root = Path(self.root)
        build_kernel = runpy.run_path(str(root / "scripts" / "build_kernel.py"))["build_kernel"]
        try:
            target = build_kernel(root)
        except (OSError, subprocess.CalledProcessError) as exc:
            print(f"lsg-db: the C search kernel was not built ({exc}); the planner will use "
                  "its scipy and Python searches", file=sys.stderr)
            return
        build_data["pure_python"] = False
        build_data["infer_tag"] = True
        if version != "editable":
            build_data["force_include"][str(target)] = str(target.relative_to(root))
