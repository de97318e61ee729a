# PyInstaller spec for the wcnav desktop bundle (onedir): `packaging/build.sh` runs it.
# The bundle starts the GUI (`wcnav gui` arguments: [SCENARIO] [--preview] [--screenshot FILE.png] ...).
# -*- mode: python -*-
from pathlib import Path

from PyInstaller.utils.hooks import collect_data_files, collect_submodules

ROOT = Path(SPECPATH).resolve().parent  # noqa: F821 - SPECPATH is set by PyInstaller

datas = []
datas += collect_data_files("wcnav_core")  # the built-in scenarios (package data)
datas += collect_data_files("wcnav_app")  # icons
datas += [(str(ROOT / "resources" / "profiles"), "resources/profiles")]

hiddenimports = []
hiddenimports += collect_submodules("wcnav_core")  # imported lazily by the GUI (simulator, drive links, sensors)
hiddenimports += collect_submodules("wcnav_app")
hiddenimports += ["OpenGL.platform.glx", "OpenGL.platform.egl", "OpenGL.arrays.numpymodule", "OpenGL.arrays.ctypesarrays"]

# Heavy libraries the GUI never loads: open3d (only for reading .pcd files and the benchmarks' reference),
# matplotlib (headless CLI figures), and GUI toolkits we do not use.
excludes = ["open3d", "matplotlib", "tkinter", "IPython", "PyQt5", "PyQt6", "pytest", "hypothesis"]

a = Analysis(  # noqa: F821
    [str(ROOT / "packaging" / "launch.py")],
    pathex=[str(ROOT / "src"), str(ROOT / "app")],
    datas=datas,
    hiddenimports=hiddenimports,
    excludes=excludes,
    noarchive=False,
)
pyz = PYZ(a.pure)  # noqa: F821
exe = EXE(  # noqa: F821
    pyz,
    a.scripts,
    [],
    exclude_binaries=True,
    name="wcnav",
    icon=str(ROOT / "resources" / "icons" / "wcnav.png"),
    console=True,  # keeps stderr for the one-line errors of bad input
)
coll = COLLECT(exe, a.binaries, a.datas, strip=False, upx=False, name="wcnav")  # noqa: F821
