"""Datasets written atomically: a temporary file in the target's folder, then ``os.replace``.

A run killed while saving leaves the previous file whole (or none), never a truncated one. The
kedro-datasets datasets write through ``self._fs.open(path, "wb")`` (fsspec); the subclasses here
give them, for the local filesystem, a filesystem whose write-mode ``open`` writes
``.<name>.<random>.tmp`` beside the target and replaces the target when the file closes without
error (fsspec's own transactions write to the system temp folder, which may be another device).
The catalog names these classes (``ped_pipeline.datasets.atomic.ParquetDataset`` ...); docs/runs.md.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from kedro_datasets.json import JSONDataset as _JSONDataset
from kedro_datasets.matplotlib import MatplotlibDataset as _MatplotlibDataset
from kedro_datasets.pandas import CSVDataset as _CSVDataset
from kedro_datasets.pandas import ParquetDataset as _ParquetDataset
from kedro_datasets.pickle import PickleDataset as _PickleDataset
from kedro_datasets.text import TextDataset as _TextDataset


def _file_mode() -> int:
    """The mode a plain ``open`` would give a new file (mkstemp gives 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextmanager
def replace_atomically(path: str | os.PathLike) -> Iterator[Path]:
    """Yields a temporary path beside ``path``; on success it replaces ``path``, else it is removed."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        os.chmod(temporary, _file_mode())
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


class AtomicLocalFiles:
    """An fsspec local filesystem whose write-mode ``open`` goes through :func:`replace_atomically`."""

    def __init__(self, fs: Any) -> None:
        self._fs = fs

    def __getattr__(self, name: str) -> Any:
        if name == "_fs":  # not yet set (unpickling)
            raise AttributeError(name)
        return getattr(self._fs, name)

    @contextmanager
    def open(self, path: str, mode: str = "rb", **kwargs: Any) -> Iterator[Any]:
        if not any(flag in mode for flag in "wx"):  # reads and appends go to the file itself
            with self._fs.open(path, mode, **kwargs) as file:
                yield file
            return
        with replace_atomically(path) as temporary:
            with self._fs.open(str(temporary), mode, **kwargs) as file:
                yield file


class AtomicWrites:
    """Mixin for an fsspec dataset (``_fs``, ``_protocol``): local saves are atomic."""

    def save(self, data: Any) -> None:
        plain = self._fs
        if self._protocol == "file":
            self._fs = AtomicLocalFiles(plain)
        try:
            super().save(data)
        finally:
            self._fs = plain


class ParquetDataset(AtomicWrites, _ParquetDataset):
    """``pandas.ParquetDataset``, saved atomically."""


class CSVDataset(AtomicWrites, _CSVDataset):
    """``pandas.CSVDataset``, saved atomically."""


class JSONDataset(AtomicWrites, _JSONDataset):
    """``json.JSONDataset``, saved atomically."""


class TextDataset(AtomicWrites, _TextDataset):
    """``text.TextDataset``, saved atomically."""


class MatplotlibDataset(AtomicWrites, _MatplotlibDataset):
    """``matplotlib.MatplotlibDataset``, saved atomically."""


class PickleDataset(AtomicWrites, _PickleDataset):
    """``pickle.PickleDataset``, saved atomically."""
