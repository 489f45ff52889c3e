"""Writing output files: whole or not at all, readable as any file the user writes."""

from __future__ import annotations

import os
import tempfile


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path, write) -> str:
    """Call ``write(tmp_path)``, then rename onto ``path`` (absolute, returned); on any
    error leave nothing behind. The file gets the mode ``open()`` would give it (0666 less
    the umask), not the 0600 of a temporary file: a replay HTML or a policy export is made
    to be shared."""
    path = os.path.abspath(os.fspath(path))
    folder = os.path.dirname(path)
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"no directory {folder} to write {os.path.basename(path)} into")
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path
