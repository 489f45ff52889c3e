"""Writing output files: whole or not at all, readable as any file the user writes."""

from __future__ import annotations

import os
import secrets


def atomic_write(path, write) -> str:
    """Call ``write(tmp_path)``, then rename onto ``path`` (absolute, returned); on any
    error leave nothing behind. The temporary file is created with mode 0666, which the
    kernel reduces by the umask, as for open(): not the 0600 of ``tempfile.mkstemp``, since
    a replay HTML or a policy export is made to be shared."""
    path = os.path.abspath(os.fspath(path))
    folder = os.path.dirname(path)
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"no directory {folder} to write {os.path.basename(path)} into")
    while True:
        tmp = os.path.join(folder, f".{os.path.basename(path)}.{secrets.token_hex(6)}.tmp")
        try:
            os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
            break
        except FileExistsError:
            continue
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def read_npz(path, what: str, error=ValueError) -> dict:
    """The arrays of the .npz at ``path`` as a dict, never unpickling anything. A missing
    file raises FileNotFoundError; a directory, a file that is not an .npz archive or a
    corrupt one raises ``error`` naming the path and ``what`` it should be ("a dnpr plan")."""
    import zipfile

    import numpy as np

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"no file at {path} ({what} was expected)")
    if os.path.isdir(path):
        raise error(f"{path} is a directory, not {what}")
    if not zipfile.is_zipfile(path):  # (numpy would offer to unpickle it)
        raise error(f"{path} is not {what}: not an .npz archive")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: np.asarray(z[k]) for k in z.files}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:
        raise error(f"{path} is not a readable .npz ({what}): {e}") from None
