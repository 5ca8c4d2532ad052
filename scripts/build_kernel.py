"""Compile the planner's C search kernel (``planner/_csearch.c``) in place.

Run by the install (``hatch_build.py``) and by ``make setup`` when the C file changed:
``python scripts/build_kernel.py``. The module has no dependency but Python's own headers; it
is compiled with the C compiler Python was built with (``$CC`` overrides it).
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import sysconfig
from pathlib import Path

SOURCE = Path("planner") / "_csearch.c"


def build_kernel(root: Path, *, say: bool = False) -> Path:
    """Compile ``planner/_csearch.c`` under ``root`` unless the module is newer; its path.
    ``say``: print what was built."""
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    source = root / SOURCE
    target = source.with_name("_csearch" + suffix)
    if target.exists() and target.stat().st_mtime >= source.stat().st_mtime:
        return target
    cc = shlex.split(os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc")
    include = sysconfig.get_paths()["include"]
    tmp = target.with_name(target.name + ".tmp")
    cmd = [*cc, "-O2", "-fPIC", "-shared", "-std=c11", "-Wall", "-Werror",
           f"-I{include}", str(source), "-o", str(tmp)]
    subprocess.run(cmd, check=True)
    tmp.replace(target)  # a failed or interrupted build never leaves a broken module
    if say:
        print(f"built {target}", file=sys.stderr)
    return target


if __name__ == "__main__":
    build_kernel(Path(__file__).resolve().parent.parent, say=True)
