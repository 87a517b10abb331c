"""A folder of raw recordings: one track file per recording, found anywhere below ``path``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path, PurePosixPath
from typing import Any

import pandas as pd
from kedro.io import AbstractDataset, DatasetError


class RecordingsDataset(AbstractDataset[dict[str, pd.DataFrame], dict[str, Callable[[], str]]]):
    """Raw recordings below ``path``.

    A recording is a file whose name ends with ``filename_suffix``; its key is its folder relative to
    ``path`` when the suffix is a whole file name (SinD: ``Chongqing/6_22_NR_1``), else the file's
    path without extension (xy files: ``eth/seq_01``). ``load`` returns one lazy loader per
    recording, giving the file's text, so that one unreadable file can be reported, not fatal.
    ``save`` writes each DataFrame as ``<path>/<key>/<filename_suffix>`` (used by the demo) and
    removes the track files of recordings it no longer holds, so a smaller demo leaves no stale
    recordings behind; saving an empty dict touches nothing.
    """

    def __init__(
        self,
        path: str,
        filename_suffix: str = "Ped_smoothed_tracks.csv",
        metadata: dict[str, Any] | None = None,
    ):
        self._path = Path(path)
        self._suffix = filename_suffix
        self.metadata = metadata

    def _found(self) -> dict[str, Path]:
        names = sorted(
            p
            for p in self._path.rglob(f"*{self._suffix}")
            if p.is_file()
            and not any(part.startswith(".") for part in p.relative_to(self._path).parts)
        )
        return {self._key(p): p for p in names}

    def _files(self) -> dict[str, Path]:
        if not self._path.is_dir():
            raise DatasetError(f"raw_dir '{self._path}' does not exist or is not a folder")
        files = self._found()
        if not files:
            wanted = f"a file named '{self._suffix}'" if self._suffix else "any file"
            raise DatasetError(f"raw_dir '{self._path}' holds no recording ({wanted} below it)")
        return files

    def _key(self, file: Path) -> str:
        relative = PurePosixPath(file.relative_to(self._path).as_posix())
        if self._suffix and file.name == self._suffix:
            return str(relative.parent)
        return str(relative.with_suffix(""))

    def load(self) -> dict[str, Callable[[], str]]:
        return {key: (lambda p=path: p.read_text()) for key, path in self._files().items()}

    def save(self, data: dict[str, pd.DataFrame]) -> None:
        if data and self._path.is_dir():
            for key, stale in self._found().items():
                if key not in data:
                    stale.unlink()
        for key, frame in data.items():
            target = self._path / key / self._suffix
            target.parent.mkdir(parents=True, exist_ok=True)
            frame.to_csv(target, index=False)

    def _exists(self) -> bool:
        try:
            return bool(self._files())
        except DatasetError:
            return False

    def _describe(self) -> dict[str, Any]:
        return {"path": str(self._path), "filename_suffix": self._suffix}
