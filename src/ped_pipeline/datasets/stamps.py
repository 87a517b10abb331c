"""Fit stamps: what is fitted together is stamped together, and checked on load.

Beside each stamped file ``<file>`` sits ``<file>.stamp.json``::

    {
        "fit_id": "<Kedro session id of the run that wrote it>",
        "sha256": "<hash of <file>>",
        "derived_from": {"<source file>": {"fit_id": ..., "sha256": ...}},
    }

A dataset names its partners (``fitted_with``: files written by the same fit, e.g. the encoder and
its normalisation) and its sources (``derived_from``: files its content was computed from, e.g. the
embeddings from the encoder pair, a cluster index from the vectors it indexes). Loading refuses,
with a :class:`~ped_pipeline.errors.UserError` naming both files, a file whose bytes differ from its
stamp (corrupted, or rewritten without its stamp by a killed run), a partner with another fit id,
and a source whose bytes changed since. The stamp is written after the file (both atomically), so a
run killed in between leaves a file that its stamp refuses. The fit id is set by
:class:`~ped_pipeline.hooks.data_root.DataRootHook` (the run's session id); docs/runs.md.
A file loaded from an MLflow run (``run_id``) is MLflow's copy and is not checked.
"""

from __future__ import annotations

import json
import uuid
from pathlib import Path
from typing import Any

from kedro.utils import find_kedro_project

from ped_pipeline.datasets.atomic import JSONDataset, ParquetDataset, replace_atomically
from ped_pipeline.errors import UserError
from ped_pipeline.hashing import file_sha256

RERUN = "rerun the stage that writes them (see docs/runs.md, 'Fitted artifacts')"


def stamp_path(path: str | Path) -> Path:
    return Path(f"{path}.stamp.json")


def read_stamp(path: str | Path) -> dict | None:
    stamp = stamp_path(path)
    if not stamp.is_file():
        return None
    try:
        return json.loads(stamp.read_text())
    except ValueError as error:
        raise UserError(f"{stamp}: unreadable fit stamp of {path} ({error}); {RERUN}") from error


def on_disk(name: str, root: Path | None) -> Path:
    """Where a partner or source named in the catalog lies: a relative name is relative to the
    project ``root`` (as Kedro reads a dataset's own ``filepath``), not to the working directory."""
    path = Path(name)
    return path if path.is_absolute() or root is None else root / path


def write_stamp(
    path: str | Path, fit_id: str, derived_from: list[str], root: Path | None = None
) -> None:
    """Stamps ``path`` (already written) with ``fit_id``, its hash and its sources' stamps."""
    sources = {}
    for source in derived_from:
        file = on_disk(source, root)
        if not file.is_file():
            raise UserError(f"{path} is derived from {source}, which does not exist")
        stamp = read_stamp(file) or {}
        sources[source] = {"fit_id": stamp.get("fit_id"), "sha256": file_sha256(file)}
    content = {"fit_id": fit_id, "sha256": file_sha256(path), "derived_from": sources}
    with replace_atomically(stamp_path(path)) as temporary:
        temporary.write_text(json.dumps(content, indent=1))


def check_stamp(
    path: str | Path, fitted_with: list[str], derived_from: list[str], root: Path | None = None
) -> dict:
    """The stamp of ``path`` after checking it against the file, its partners and its sources."""
    stamp = read_stamp(path)
    if stamp is None:
        raise UserError(
            f"{path} has no fit stamp {stamp_path(path)} (written by an interrupted run or an "
            f"older version): {RERUN}"
        )
    if file_sha256(path) != stamp.get("sha256"):
        raise UserError(
            f"{path} does not match its fit stamp {stamp_path(path)} (corrupted, or rewritten by "
            f"an interrupted run): {RERUN}"
        )
    for partner in fitted_with:
        file = on_disk(partner, root)
        other = read_stamp(file) if file.is_file() else None
        other_id = (other or {}).get("fit_id")
        if other_id != stamp["fit_id"]:
            raise UserError(
                f"{path} (fit {stamp['fit_id']}) and {partner} (fit {other_id}) do not belong "
                f"together: they were written by different runs (an interrupted or overlapping "
                f"run); {RERUN}"
            )
    for source in derived_from:
        recorded = stamp.get("derived_from", {}).get(source)
        if recorded is None:
            raise UserError(f"{path}: its fit stamp does not record its source {source}; {RERUN}")
        file = on_disk(source, root)
        if not file.is_file() or file_sha256(file) != recorded["sha256"]:
            raise UserError(
                f"{path} was computed from another {source} (fit {recorded['fit_id']}) than the "
                f"one now on disk: {RERUN}"
            )
    return stamp


class FitStamped:
    """Mixin for a dataset with ``_filepath`` (local): stamps on save, checks on load.

    ``fit_id`` is set on the instance before a save (DataRootHook, the run's session id); outside a
    Kedro run each save draws a new one.
    """

    fit_id: str | None = None

    def _stamp_options(self, fitted_with: list[str] | None, derived_from: list[str] | None) -> None:
        self._fitted_with = [str(p) for p in fitted_with or []]
        self._derived_from = [str(p) for p in derived_from or []]

    def _check_stamp(self) -> None:
        if getattr(self, "run_id", None):  # kedro-mlflow reads MLflow's copy of an older run
            return
        path = str(self._get_load_path())
        check_stamp(path, self._fitted_with, self._derived_from, find_kedro_project(Path(path)))

    def _write_stamp(self, path: str | Path) -> None:
        """Stamps ``path``, the file just saved (``_get_save_path`` fails once it exists)."""
        write_stamp(
            path,
            self.fit_id or uuid.uuid4().hex,
            self._derived_from,
            find_kedro_project(Path(path)),
        )


class StampedOptions:
    """``__init__`` taking ``fitted_with`` / ``derived_from`` for a kedro-datasets subclass."""

    def __init__(
        self,
        *,
        fitted_with: list[str] | None = None,
        derived_from: list[str] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        self._stamp_options(fitted_with, derived_from)

    def load(self) -> Any:
        self._check_stamp()
        return super().load()

    def save(self, data: Any) -> None:
        path = str(self._get_save_path())
        super().save(data)
        self._write_stamp(path)


class StampedJSONDataset(StampedOptions, FitStamped, JSONDataset):
    """``json.JSONDataset``, saved atomically, with a fit stamp."""


class StampedParquetDataset(StampedOptions, FitStamped, ParquetDataset):
    """``pandas.ParquetDataset``, saved atomically, with a fit stamp."""
