"""Is SAPIEN's Vulkan renderer usable here? One clear message naming the fix, not a traceback.

On a CPU-only machine SAPIEN renders through Mesa's lavapipe, which must be ≥ 24.3 (docs/design.md §3).
``python -m bench.renderer_check`` exits 0 when rendering works, 1 with the fix otherwise.
"""

from __future__ import annotations

import os
import subprocess
import sys

FIX = ("install Mesa's Vulkan software renderer (lavapipe) >= 24.3: run scripts/setup.sh, or as root on Debian 12: "
       "enable bookworm-backports and `apt-get install -t bookworm-backports mesa-vulkan-drivers`")
MIN_MESA = (24, 3)


class RendererUnavailable(RuntimeError):
    pass


def mesa_version() -> tuple[int, ...] | None:
    try:
        out = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "mesa-vulkan-drivers"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0 or not out.stdout.strip():
        return None
    head = out.stdout.strip().split("-")[0].split("~")[0]
    try:
        return tuple(int(x) for x in head.split(".")[:2])
    except ValueError:
        return None


def check_renderer() -> str:
    """Returns the device summary line; raises :class:`RendererUnavailable` with the fix."""
    if os.environ.get("SID_BENCH_SKIP_RENDER_CHECK"):
        return "skipped"
    v = mesa_version()
    if v is not None and v < MIN_MESA:
        raise RendererUnavailable(f"Mesa lavapipe {'.'.join(map(str, v))} is too old (< 24.3); {FIX}")
    try:
        import sapien

        summary = sapien.render.get_device_summary()
    except Exception as e:  # noqa: BLE001 — any failure here means the same thing to the user
        raise RendererUnavailable(f"SAPIEN cannot start its Vulkan renderer ({type(e).__name__}: {e}); {FIX}") from None
    if "Supported: 1" not in summary:
        raise RendererUnavailable(f"no Vulkan device SAPIEN can render with; {FIX}")
    return summary.strip().splitlines()[0]


def main() -> int:
    try:
        line = check_renderer()
    except RendererUnavailable as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"renderer ok: {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
