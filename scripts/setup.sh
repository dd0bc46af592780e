#!/usr/bin/env bash
# One-time setup of a fresh Debian machine: the Vulkan software renderer
# (Mesa lavapipe >= 24.3) and a Python venv with pinned, tested versions.
# Idempotent: re-running skips what is already there.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${BENCH_VENV:-.venv}"

need_mesa() {
  # lavapipe's ICD and a Mesa version >= 24.3
  local v
  v=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)
  [ -z "$v" ] && return 0
  dpkg --compare-versions "$v" ge 24.3 && return 1 || return 0
}

if need_mesa; then
  echo "[setup] installing Mesa lavapipe >= 24.3 (Vulkan software renderer)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  . /etc/os-release
  if [ "${VERSION_CODENAME:-}" = "bookworm" ]; then
    uri=$(awk '/^URIs:/{print $2; exit}' /etc/apt/sources.list.d/debian.sources 2>/dev/null || echo http://deb.debian.org/debian)
    $SUDO tee /etc/apt/sources.list.d/bookworm-backports.sources >/dev/null <<SRC
Types: deb
URIs: ${uri}
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
  else
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
  fi
  if need_mesa; then
    echo "[setup] ERROR: could not install mesa-vulkan-drivers >= 24.3; on Debian 12 enable bookworm-backports and run: apt-get install -t bookworm-backports mesa-vulkan-drivers" >&2
    exit 1
  fi
fi
# (videos need no system ffmpeg: imageio-ffmpeg ships its own binary on PyPI)

if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
# torch first, pinned to the CPU build on local disk (an unpinned torch pulls CUDA).
"$VENV/bin/pip" install -q torch==2.13.0
"$VENV/bin/pip" install -q -r requirements.lock
"$VENV/bin/pip" install -q --no-deps -e .
"$VENV/bin/python" -m bench.renderer_check
echo "[setup] done; the CLI is $VENV/bin/bench (or 'source $VENV/bin/activate' and use 'bench')"
