"""Where a project's runs leave the predictor folder: the ``predictor`` dataset of its catalog.

The one module of the core that uses Kedro (the project's config loader), and only inside
:func:`predictor_folder`, which only ``Predictor.from_project`` calls: importing it imports no Kedro
(the import-linter contract lists this import as its one exception).
"""

from __future__ import annotations

from pathlib import Path

from .observed import PredictInputError


def predictor_folder(project: str | Path = ".", env: str | None = None) -> Path:
    """The folder of the ``predictor`` dataset of ``project``'s catalog in ``env`` (the run's
    environment, e.g. ``sind``), resolved by the project's own config loader."""
    from kedro.framework.session import KedroSession
    from kedro.framework.startup import bootstrap_project

    root = Path(project).resolve()
    bootstrap_project(root)
    with KedroSession.create(project_path=root, env=env) as session:
        config = session.load_context().config_loader["catalog"]
    folder = root / config["predictor"]["filepath"]
    if not folder.is_dir():
        raise PredictInputError(
            f"{folder}: no predictor folder; run `kedro run{f' --env={env}' if env else ''}` first"
        )
    return folder
