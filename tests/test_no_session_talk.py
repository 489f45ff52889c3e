"""The project speaks of the project alone: no tracked file refers to numbered work sessions.

A decision, a figure or a finding is referred to by its topic (a BUILD_NOTES heading), its
command and its commit, never by when it was made. Reads the files git tracks (the tree
itself where there is no git checkout); well under a second.
"""

import pathlib
import re
import subprocess

ROOT = pathlib.Path(__file__).resolve().parent.parent
PATTERN = re.compile(r"\bsessions? [0-9]", re.IGNORECASE)  # singular or plural, then a digit
SKIP_DIRS = {".git", ".venv", "build", "dist", "__pycache__", ".pytest_cache", ".jax_cache"}


def _tracked() -> list[pathlib.Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout
        return [ROOT / p for p in out.decode().split("\0") if p]
    except (OSError, subprocess.CalledProcessError):  # no git, or not a checkout
        return [p for p in ROOT.rglob("*")
                if p.is_file() and not SKIP_DIRS & set(p.relative_to(ROOT).parts)]


def test_no_tracked_file_mentions_a_numbered_session():
    hits = []
    for path in _tracked():
        try:
            text = path.read_bytes().decode("utf-8")
        except (OSError, UnicodeDecodeError):  # binary files (npz, png) and vanished ones
            continue
        for i, line in enumerate(text.splitlines(), 1):
            if PATTERN.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()[:80]}")
    assert not hits, f"{len(hits)} lines speak of numbered sessions:\n" + "\n".join(hits)
