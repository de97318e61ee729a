#!/usr/bin/env bash
# Regenerate the README's screenshots from the application itself, so that they cannot drift from it:
#   bash tools/screenshots.sh            (uses .venv/bin/python; PYTHON=... to use another interpreter)
# The 3D view needs OpenGL: without a display the script starts a virtual one (Xvfb, software rendering).
# Writes resources/screenshots/preview.png and execution.png; the README explains every element of both.
set -euo pipefail
cd "$(dirname "$0")/.."

PY="${PYTHON:-.venv/bin/python}"
OUT=resources/screenshots
WORLD=paper-static  # the GUI's default world
mkdir -p "$OUT"
# a throw-away settings folder: the user's last world, profile and window layout must not leak into the images
WCNAV_CONFIG_DIR="$(mktemp -d)"
export WCNAV_CONFIG_DIR
trap 'rm -rf "$WCNAV_CONFIG_DIR"' EXIT
export LIBGL_ALWAYS_SOFTWARE=1

shoot() {
  if [ -n "${DISPLAY:-}" ]; then
    "$PY" -m wcnav_app "$@"
  else
    xvfb-run -a -s "-screen 0 1600x1000x24" "$PY" -m wcnav_app "$@"
  fi
}

shoot "$WORLD" --preview --screenshot "$OUT/preview.png"
shoot "$WORLD" --execute-s 8 --screenshot "$OUT/execution.png"
echo "screenshots: $OUT/preview.png $OUT/execution.png"
