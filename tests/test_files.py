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
