#!/usr/bin/env bash
# Install the Debian packages lsg-db needs, only when they are missing (idempotent).
set -euo pipefail
PY=${PY:-python3}
need=()
"$PY" -c 'import venv, ensurepip' 2>/dev/null || need+=(python3-venv)
command -v g++ >/dev/null 2>&1 || need+=(g++)  # pybullet compiles its extension from source
command -v gcc >/dev/null 2>&1 || need+=(gcc)  # the planner's C search kernel (hatch_build.py)
command -v make >/dev/null 2>&1 || need+=(make)
# open3d (the vision extra) links against libusb at import time on some machines
ldconfig -p 2>/dev/null | grep "libusb-1.0.so.0" >/dev/null || need+=(libusb-1.0-0)
[ ${#need[@]} -eq 0 ] && exit 0
echo "installing Debian packages: ${need[*]}"
sudo=""
[ "$(id -u)" -eq 0 ] || sudo=sudo
$sudo apt-get update -q
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q "${need[@]}"
