"""Slim the device wheels in .whl/ so a call's carry has room for train states.

    python scripts/slim_wheels.py [--dir .whl]

A device call carries the tracked tree, the wheels and what it names, 64 MiB in all
(BUILD_NOTES "Training runs", its opening). Of the wheels `../shared/tools/device-wheels.sh` fetches,
mujoco_mjx's holds 6.5 MB (compressed) of test meshes and pictures (`mujoco/mjx/test_data/`)
that nothing imports, and glfw and PyOpenGL serve only on-screen and EGL rendering, which
training, evaluation and the sweeps never load (MuJoCo imports its renderers inside
try/except). This rewrites the mjx wheel without its test data (its RECORD without those
lines, so pip installs it as any wheel) and moves the two rendering wheels to DIR/../.whl_gui
(kept, to carry by hand for a render on the device). Run again, it changes nothing.
"""

from __future__ import annotations

import argparse
import glob
import os
import shutil
import sys
import zipfile

TEST_DATA = "/mjx/test_data/"
RENDERING = ("glfw-", "pyopengl-", "PyOpenGL-")


def slim_mjx(path: str) -> int:
    """Rewrite the wheel at ``path`` without its test data; returns the bytes saved."""
    with zipfile.ZipFile(path) as z:
        if not any(TEST_DATA in i.filename for i in z.infolist()):
            return 0
        tmp = path + ".part"
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as out:
            for info in z.infolist():
                if TEST_DATA in info.filename:
                    continue
                data = z.read(info)
                if info.filename.endswith(".dist-info/RECORD"):
                    lines = data.decode().splitlines(keepends=True)
                    data = "".join(ln for ln in lines if TEST_DATA not in ln).encode()
                out.writestr(info, data)
    before = os.path.getsize(path)
    os.replace(tmp, path)
    return before - os.path.getsize(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dir", default=".whl", help="the wheels' folder (default .whl)")
    args = ap.parse_args(argv)
    if not os.path.isdir(args.dir):
        print(f"slim_wheels: no folder {args.dir}: fetch the wheels first "
              "(../shared/tools/device-wheels.sh)", file=sys.stderr)
        return 2
    mjx = glob.glob(os.path.join(args.dir, "mujoco_mjx-*.whl"))
    if not mjx:
        print(f"slim_wheels: no mujoco_mjx wheel in {args.dir}", file=sys.stderr)
        return 2
    for path in mjx:
        saved = slim_mjx(path)
        print(f"{os.path.basename(path)}: {saved / 1e6:.1f} MB of test data removed")
    gui = os.path.join(os.path.dirname(os.path.abspath(args.dir)), ".whl_gui")
    for path in sorted(glob.glob(os.path.join(args.dir, "*.whl"))):
        if os.path.basename(path).startswith(RENDERING):
            os.makedirs(gui, exist_ok=True)
            shutil.move(path, os.path.join(gui, os.path.basename(path)))
            print(f"{os.path.basename(path)}: moved to {gui} (rendering only)")
    total = sum(os.path.getsize(p) for p in glob.glob(os.path.join(args.dir, "*.whl")))
    print(f"{args.dir}: {total / 2**20:.1f} MiB of wheels")
    return 0


if __name__ == "__main__":
    sys.exit(main())
