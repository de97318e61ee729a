"""The core is headless: importing every wcnav_core module pulls in no Qt, pyqtgraph or OpenGL."""

from __future__ import annotations

import json
import subprocess
import sys


def test_core_imports_no_gui_modules():
    code = r"""
import importlib, json, pkgutil, sys
import wcnav_core
names = [m.name for m in pkgutil.walk_packages(wcnav_core.__path__, "wcnav_core.")]
for n in names:
    importlib.import_module(n)
bad = sorted(m for m in sys.modules if m.split(".")[0] in {"PySide6", "PyQt5", "PyQt6", "pyqtgraph", "OpenGL", "shiboken6"})
print(json.dumps({"modules": names, "bad": bad}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(data["modules"]) >= 5
    assert data["bad"] == []
