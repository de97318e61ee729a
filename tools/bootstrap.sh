#!/usr/bin/env bash
# One-step set-up for a fresh Debian 12 machine (run as root), then the main job:
#   bash tools/bootstrap.sh gui    install everything, start the GUI on the default scenario
#   bash tools/bootstrap.sh test   install everything, run the whole test suite (no display needed)
# Idempotent: system packages are installed only where missing, the virtual environment is reused.
set -euo pipefail
cd "$(dirname "$0")/.."

job="${1:-gui}"
shift || true

# libusb: open3d; libgl1..libxcb-cursor0: Qt; xvfb..mesa: OpenGL views under a virtual display;
# libfreenect: the Kinect and its fakenect replay; python3-venv: the environment itself.
APT_PACKAGES=(python3 python3-venv python3-pip libusb-1.0-0 libgl1 libegl1 libxkbcommon-x11-0 libxcb-cursor0
  libxcb-icccm4 libxcb-image0 libxcb-keysyms1 libxcb-randr0 libxcb-render-util0 libxcb-shape0 libxcb-xinerama0
  libxcb-xkb1 libfontconfig1 libdbus-1-3 xvfb xauth libgl1-mesa-dri libfreenect0.5 libfreenect-bin)

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "bootstrap: installing system packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "bootstrap: creating the virtual environment in .venv"
  "$PY" -m venv .venv
fi
if [ ! -f .venv/.installed ] || [ pyproject.toml -nt .venv/.installed ]; then
  echo "bootstrap: installing wcnav and its Python dependencies"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e ".[dev]"
  touch .venv/.installed
fi

case "$job" in
  gui)
    exec .venv/bin/wcnav gui "$@"
    ;;
  test)
    .venv/bin/ruff check .
    .venv/bin/lint-imports --no-cache | tail -n 6  # the layer contracts (pyproject.toml); pipefail keeps its verdict
    # Qt fixes its platform per process: widget and core tests run offscreen, the OpenGL views under Xvfb
    # with Mesa's software renderer (the offscreen platform cannot create an OpenGL context).
    rc=0
    QT_QPA_PLATFORM=offscreen .venv/bin/python -m pytest -m "not slow" -p no:xvfb --ignore=tests/gui3d "$@" || rc=$?
    if [ -d tests/gui3d ]; then
      rc3=0
      LIBGL_ALWAYS_SOFTWARE=1 .venv/bin/python -m pytest -m "not slow" tests/gui3d "$@" || rc3=$?
      [ "$rc3" -eq 5 ] && rc3=0
      [ "$rc" -eq 0 ] && rc=$rc3
    fi
    exit "$rc"
    ;;
  *)
    echo "usage: bash tools/bootstrap.sh gui|test" >&2
    exit 2
    ;;
esac
