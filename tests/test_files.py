"""Output files: written whole or not at all, with the mode open() would give them."""

import os
import stat

import pytest

from dnpr.files import atomic_write


def test_atomic_write_gives_the_usual_mode_and_leaves_nothing_on_error(tmp_path):
    mask = os.umask(0o022)
    try:
        path = atomic_write(tmp_path / "replay.html", lambda tmp: open(tmp, "w").write("<html>"))
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o644  # not a temporary file's 0600
        assert open(path).read() == "<html>"

        def fail(tmp):
            open(tmp, "w").write("half")
            raise RuntimeError("disk full")

        with pytest.raises(RuntimeError, match="disk full"):
            atomic_write(tmp_path / "other.html", fail)
        assert sorted(os.listdir(tmp_path)) == ["replay.html"]
        with pytest.raises(FileNotFoundError, match="no directory"):
            atomic_write(tmp_path / "missing" / "x.html", fail)
    finally:
        os.umask(mask)


def test_packaged_configs_ship_inside_the_package_and_read_from_anywhere(tmp_path):
    """The configs the library reads at run time (eval --ranges authors) are package data
    (dnpr/configs, listed in pyproject's package-data; configs/ links there) and are found
    from another working directory."""
    import subprocess
    import sys
    import tomllib

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, "pyproject.toml"), "rb") as f:
        data = tomllib.load(f)["tool"]["setuptools"]["package-data"]["dnpr"]
    assert "configs/*.yaml" in data
    assert os.path.realpath(os.path.join(root, "configs")) == os.path.join(root, "dnpr", "configs")
    code = ("from dnpr.config import TrainConfig, packaged_config; "
            "from dnpr.planning.evaluate import with_object_ranges; "
            "r = with_object_ranges(TrainConfig(), 'authors').env.randomization; "
            "print(packaged_config('authors'), tuple(r.friction), r.mass_distribution)")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    path, rest = out.stdout.split(" ", 1)
    assert path.endswith(os.path.join("dnpr", "configs", "authors.yaml"))
    assert rest.strip() == "(0.3, 1.0) log_uniform"


def test_shipped_policies_are_package_data_and_every_file_read_is_listed():
    """The shipped bank and the legacy policy live inside the package (dnpr/checkpoints;
    checkpoints/ links there) and every file loading them reads matches pyproject's
    package-data (found by an audit hook on open; the train states are left out)."""
    import fnmatch
    import sys
    import tomllib

    from dnpr.evalfile import LEGACY_POLICY, SHIPPED_POLICY
    from dnpr.planning import policies

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    package = os.path.join(root, "dnpr")
    with open(os.path.join(root, "pyproject.toml"), "rb") as f:
        globs = tomllib.load(f)["tool"]["setuptools"]["package-data"]["dnpr"]
    assert os.path.realpath(os.path.join(root, "checkpoints")) == os.path.join(package,
                                                                            "checkpoints")
    for path in (SHIPPED_POLICY, LEGACY_POLICY):
        assert os.path.realpath(path).startswith(package + os.sep), path
    opened, recording = [], [True]

    def hook(event, args):  # an audit hook cannot be removed: it stops recording instead
        if recording[0] and event == "open" and isinstance(args[0], (str, os.PathLike)):
            opened.append(os.path.realpath(args[0]))

    sys.addaudithook(hook)
    policies.clear_caches()
    try:
        policies.load_bank(SHIPPED_POLICY)
        policies.load_bank(LEGACY_POLICY)
    finally:
        recording[0] = False
    read = sorted({os.path.relpath(p, package) for p in opened
                   if p.startswith(os.path.join(package, "checkpoints") + os.sep)})
    assert any(r.endswith("bank.json") for r in read) and any(r.endswith("arrays.npz")
                                                             for r in read), read
    unlisted = [r for r in read if not any(fnmatch.fnmatchcase(r, g) and r.count("/") ==
                                           g.count("/") for g in globs)]
    assert not unlisted, unlisted
    assert not [g for g in globs if "train_state" in g]


def _load_script(name):
    import importlib.util
    path = os.path.join(os.path.dirname(__file__), os.pardir, "scripts", f"{name}.py")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_slim_wheels_drops_the_mjx_test_data_and_its_record_lines_only(tmp_path):
    """scripts/slim_wheels.py: the rewritten mjx wheel keeps every other file byte for byte,
    its RECORD loses the test data's lines alone, the rendering wheels move aside, and a
    second run changes nothing."""
    import zipfile
    slim = _load_script("slim_wheels")
    whl = tmp_path / ".whl"
    whl.mkdir()
    mjx = whl / "mujoco_mjx-9.9-py3-none-any.whl"
    keep = {"mujoco/mjx/__init__.py": b"x = 1\n", "mujoco/mjx/_src/io.py": b"y = 2\n"}
    record = "".join(f"{n},sha256=abc,6\n" for n in [*keep, "mujoco/mjx/test_data/a.stl"])
    with zipfile.ZipFile(mjx, "w") as z:
        for name, data in keep.items():
            z.writestr(name, data)
        z.writestr("mujoco/mjx/test_data/a.stl", b"\0" * 10000)
        z.writestr("mujoco_mjx-9.9.dist-info/RECORD", record + "mujoco_mjx-9.9.dist-info/RECORD,,\n")
    (whl / "glfw-1-py3-none-any.whl").write_bytes(b"g")
    (whl / "trimesh-1-py3-none-any.whl").write_bytes(b"t")
    assert slim.main(["--dir", str(whl)]) == 0
    with zipfile.ZipFile(mjx) as z:
        names = set(z.namelist())
        assert names == {*keep, "mujoco_mjx-9.9.dist-info/RECORD"}
        assert all(z.read(n) == d for n, d in keep.items())
        rec = z.read("mujoco_mjx-9.9.dist-info/RECORD").decode()
    assert "test_data" not in rec and all(n in rec for n in keep)
    assert sorted(os.listdir(whl)) == ["mujoco_mjx-9.9-py3-none-any.whl",
                                       "trimesh-1-py3-none-any.whl"]
    assert os.listdir(tmp_path / ".whl_gui") == ["glfw-1-py3-none-any.whl"]
    before = mjx.read_bytes()
    assert slim.main(["--dir", str(whl)]) == 0 and mjx.read_bytes() == before
    assert slim.main(["--dir", str(tmp_path / "none")]) == 2
