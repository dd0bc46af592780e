#!/usr/bin/env bash
# Sets everything up (scripts/setup.sh) and runs the test suite. CI runs exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# What only the tests need: the out-of-tree example method (examples/sb3_ppo; Stable-Baselines3 is
# pinned in requirements.lock) and Debian's Chromium for the headless render test of the results page.
.venv/bin/pip install -q --no-deps -e examples/sb3_ppo
if [ ! -x /usr/bin/chromium ]; then
  echo "[test] installing Chromium (headless render test of the results page)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
fi
.venv/bin/ruff check .
.venv/bin/python -m pytest -q "$@"
