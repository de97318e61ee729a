#!/usr/bin/env bash
# Regenerate the README's screenshots (resources/screenshots/*.png) from the real application.
#   bash tools/screenshots.sh                      all of them
#   bash tools/screenshots.sh operator caregiver   only these
# The 3D view needs OpenGL: under a display it is drawn, else the script starts Xvfb (software GL) when
# xvfb-run exists, and without either the shots are taken offscreen (the 3D view then shows a placeholder).
# The user's own settings and places are never read or written: a temporary settings directory holds the
# example places (paper-static's frame).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
OUT=resources/screenshots
shots=("$@")
[ ${#shots[@]} -eq 0 ] && shots=(preview execution caregiver operator)

cfg=$(mktemp -d)
trap 'rm -rf "$cfg"' EXIT
cat >"$cfg/places.toml" <<'EOF'
version = 1
frame = "scenario paper-static"

[[place]]
name = "Kitchen"
x = 2.5
y = -2.5

[[place]]
name = "Window"
x = 2.8
y = 2.6

[[place]]
name = "Front door"
x = -2.8
y = -2.6

[[place]]
name = "Bed"
x = -2.5
y = 0.4
EOF
export WCNAV_CONFIG_DIR="$cfg" LIBGL_ALWAYS_SOFTWARE=1

run() {
  if [ -n "${DISPLAY:-}" ]; then "$@"
  elif command -v xvfb-run >/dev/null; then xvfb-run -a -s "-screen 0 1600x1000x24" "$@"
  else QT_QPA_PLATFORM=offscreen "$@"
  fi
}

for shot in "${shots[@]}"; do
  case "$shot" in
    preview) run "$PY" -m wcnav_app paper-static --preview --screenshot "$OUT/preview.png" ;;
    execution) run "$PY" -m wcnav_app paper-static --execute-s 8 --screenshot "$OUT/execution.png" ;;
    caregiver) run "$PY" -m wcnav_app paper-static --preview --screenshot "$OUT/caregiver.png" ;;
    operator) run "$PY" -m wcnav_app paper-static --operator --preview --screenshot "$OUT/operator.png" ;;
    *) echo "screenshots.sh: unknown shot '$shot' (preview, execution, caregiver, operator)" >&2; exit 2 ;;
  esac
  echo "wrote $OUT/$shot.png"
done
