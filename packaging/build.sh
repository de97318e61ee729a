#!/usr/bin/env bash
# Build the standalone wcnav bundle with PyInstaller: dist/wcnav/wcnav (+ desktop entry and icons).
#   packaging/build.sh [PYTHON]        (default: .venv/bin/python, else python3)
# Then: dist/wcnav/wcnav paper-static --preview --screenshot shot.png
# Install the desktop entry for the current user with: packaging/build.sh --install
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
install=0
if [[ "${1:-}" == "--install" ]]; then install=1; shift; fi
py="${1:-}"
if [[ -z "$py" ]]; then
  if [[ -x "$root/.venv/bin/python" ]]; then py="$root/.venv/bin/python"; else py="python3"; fi
fi
dist="${WCNAV_DIST:-$root/dist}"
work="${WCNAV_BUILD:-$root/build/pyinstaller}"
"$py" -m PyInstaller --version >/dev/null 2>&1 || { echo "build.sh: PyInstaller is missing (pip install 'wcnav[bundle]')" >&2; exit 2; }
"$py" -m PyInstaller --noconfirm --clean --log-level WARN --distpath "$dist" --workpath "$work" "$here/wcnav.spec"
# the desktop entry and the icons travel with the bundle
mkdir -p "$dist/wcnav/share/applications" "$dist/wcnav/share/icons/hicolor/256x256/apps" "$dist/wcnav/share/icons/hicolor/scalable/apps"
sed "s|^Exec=.*|Exec=$dist/wcnav/wcnav %f|; s|^TryExec=.*|TryExec=$dist/wcnav/wcnav|" "$here/wcnav.desktop" > "$dist/wcnav/share/applications/wcnav.desktop"
cp "$root/resources/icons/wcnav.png" "$dist/wcnav/share/icons/hicolor/256x256/apps/wcnav.png"
cp "$root/resources/icons/wcnav.svg" "$dist/wcnav/share/icons/hicolor/scalable/apps/wcnav.svg"
if [[ $install == 1 ]]; then
  apps="${XDG_DATA_HOME:-$HOME/.local/share}"
  mkdir -p "$apps/applications" "$apps/icons/hicolor/256x256/apps"
  cp "$dist/wcnav/share/applications/wcnav.desktop" "$apps/applications/"
  cp "$root/resources/icons/wcnav.png" "$apps/icons/hicolor/256x256/apps/"
fi
echo "$dist/wcnav/wcnav"
