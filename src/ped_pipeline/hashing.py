"""The one SHA-256 of files, for every integrity record of the project: the stamps of fitted
artifacts (``datasets.stamps``), the predictor folder's manifest (``predict.bundle``) and the
output tags of a run (``hooks.provenance``)."""

from __future__ import annotations

import hashlib
from pathlib import Path

BLOCK = 1 << 20  # bytes read at a time


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes, or of a folder's files: each one's path relative to the
    folder and its bytes, in sorted path order."""
    path = Path(path)
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(file.relative_to(path).as_posix().encode() + b"\0")
        with file.open("rb") as handle:
            while block := handle.read(BLOCK):
                digest.update(block)
    return digest.hexdigest()
