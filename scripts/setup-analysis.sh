#!/usr/bin/env bash
# Optional Debian packages of the analysis tools, installed only when missing (idempotent):
#   chromium-headless-shell   the report test opens `lsg report` output in headless Chromium
#   openjdk-17-jre-headless   only with --spark: Java for the optional Spark fleet test
#                             (then also: .venv/bin/pip install -e '.[spark]')
# Neither is needed by `make mission` or by the rest of the test suite (those tests skip).
set -euo pipefail
need=()
command -v chromium-headless-shell >/dev/null 2>&1 || command -v chromium >/dev/null 2>&1 \
    || need+=(chromium-headless-shell)
if [ "${1:-}" = "--spark" ]; then
    command -v java >/dev/null 2>&1 || need+=(openjdk-17-jre-headless)
fi
[ ${#need[@]} -eq 0 ] && exit 0
echo "installing Debian packages: ${need[*]}"
sudo=""
[ "$(id -u)" -eq 0 ] || sudo=sudo
$sudo apt-get update -q
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q "${need[@]}"
