"""Every parameter key a run is given must be one the project defines, with a valid value.

Kedro merges whatever keys the parameter files or ``--params`` hold, so a typo
(``--params=raw_dri=...``, ``chunking.chunk_lenght``) would be silently ignored and the default
used. :class:`ParameterKeysHook` checks, before anything runs and before kedro-mlflow opens a run
(``after_context_created``, ``tryfirst``):

* every key of conf/base's and the run environment's parameter files and of ``--params`` is a key
  of the schema (:func:`ped_pipeline.schema.known_keys`, derived from the section classes), or one
  the configuration reads with ``${runtime_params:key}``: else one line per unknown key, with the
  closest known one and the file;
* every value of the merged parameters passes its section class (:class:`ped_pipeline.schema.
  Parameters`, every section, also those of pipelines the run leaves out): else one line naming
  the key and the file that set it;
* a deprecated key (:data:`ped_pipeline.schema.DEPRECATED`) is used, with a warning naming the
  key to set instead.

Below a free-form mapping (a section field typed as a mapping: ``cluster.hdbscan``, ``tune.space``,
``intersections``, ``evaluation.cluster_methods.overrides``; :data:`FREE_FORM`) any key is allowed.
Keys starting with ``_`` are Kedro's private interpolation variables and are not parameters.

The nodes take their ``params:`` inputs as dicts and build the section classes themselves: a node
input hinted with a pydantic class would be replaced by the object in Kedro's parameters
(kedro.validation), and kedro-mlflow, which flattens only dicts, would log it as one parameter
instead of one per key. Kedro's own validation (multi-line ``ParameterValidationError``) so never
applies; this hook's one line comes first in any case.
"""

from __future__ import annotations

import difflib
import logging
import re
import warnings
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from kedro.framework.hooks import hook_impl
from omegaconf import OmegaConf
from pydantic import ValidationError

from ped_pipeline.errors import UserError
from ped_pipeline.parameter_model import unknown_key_message
from ped_pipeline.schema import DEPRECATED, Parameters, free_form_paths, known_keys

logger = logging.getLogger(__name__)

# Mappings whose keys are not the project's to define: the section fields typed as mappings.
FREE_FORM = frozenset(free_form_paths())
CONFIG_SUFFIXES = (".yml", ".yaml", ".json")
RUNTIME_PARAMS_REFERENCE = re.compile(r"\$\{runtime_params:\s*([^,}\s]+)")


def config_files(folder: Path, patterns: Iterable[str]) -> list[Path]:
    """The configuration files of ``folder`` matching Kedro's ``patterns`` (hidden ones aside)."""
    found = {
        path
        for pattern in patterns
        for path in folder.glob(pattern)
        if path.is_file()
        and path.suffix in CONFIG_SUFFIXES
        and not any(part.startswith(".") for part in path.relative_to(folder).parts)
    }
    return sorted(found)


def read_tree(path: Path) -> dict[str, Any]:
    """A configuration file's keys and values, interpolations left unresolved."""
    tree = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    return tree if isinstance(tree, dict) else {}


def merge_keys(into: dict[str, Any], tree: Mapping[str, Any]) -> dict[str, Any]:
    """``into`` with the keys of ``tree`` added (values of ``tree`` where ``into`` has none)."""
    for key, value in tree.items():
        if isinstance(value, Mapping) and isinstance(into.get(key), dict):
            merge_keys(into[key], value)
        elif key not in into:
            into[key] = dict(value) if isinstance(value, Mapping) else value
    return into


def dotted_tree(paths: Iterable[str]) -> dict[str, Any]:
    """``["a.b", "c"]`` → ``{"a": {"b": None}, "c": None}``."""
    tree: dict[str, Any] = {}
    for path in paths:
        *parents, leaf = path.split(".")
        node = tree
        for parent in parents:
            node = node.setdefault(parent, {})
            if not isinstance(node, dict):
                break
        else:
            node.setdefault(leaf, None)
    return tree


def is_free_form(path: str, known: Any) -> bool:
    return path in FREE_FORM or (isinstance(known, dict) and not known)


def unknown_keys(
    given: Mapping[str, Any], known: Mapping[str, Any], prefix: str = ""
) -> Iterator[tuple[str, str | None]]:
    """``(key path, closest known key path or None)`` for each key of ``given`` not in ``known``.

    The walk goes down only where both sides are mappings: below a known leaf (``null``, a number,
    a list) a value is a value, whatever its shape (value checks are not this hook's)."""
    for name, value in given.items():
        key = str(name)
        if key.startswith("_"):
            continue
        path = f"{prefix}{key}"
        if key not in known:
            match = difflib.get_close_matches(key, [str(k) for k in known], n=1, cutoff=0.6)
            yield path, f"{prefix}{match[0]}" if match else None
        elif (
            isinstance(value, Mapping)
            and isinstance(known[key], dict)
            and not is_free_form(path, known[key])
        ):
            yield from unknown_keys(value, known[key], f"{path}.")


def check_keys(
    known: Mapping[str, Any], sources: Iterable[tuple[str, Mapping[str, Any]]]
) -> list[str]:
    """One message per unknown key of each ``(source name, tree)``."""
    return [
        unknown_key_message(path, match, source)
        for source, tree in sources
        for path, match in unknown_keys(tree, known)
    ]


def set_paths(tree: Mapping[str, Any], prefix: str = "") -> Iterator[str]:
    """Every dotted key path ``tree`` sets (a mapping's own path and its keys' paths)."""
    for name, value in tree.items():
        path = f"{prefix}{name}"
        yield path
        if isinstance(value, Mapping):
            yield from set_paths(value, f"{path}.")


def source_of(path: str, sources: list[tuple[str, Mapping[str, Any]]]) -> str:
    """The last source (the one Kedro's merge keeps) that sets ``path`` or a key below it."""
    found = [
        name
        for name, tree in sources
        if any(p == path or p.startswith(f"{path}.") for p in set_paths(tree))
    ]
    return found[-1] if found else "the defaults"


def value_problems(
    parameters: Mapping[str, Any], sources: list[tuple[str, Mapping[str, Any]]]
) -> list[str]:
    """One line per value of ``parameters`` that its section class refuses, with the file."""
    try:
        Parameters.model_validate(dict(parameters))
    except ValidationError as error:
        problems = []
        for detail in error.errors():
            path = ".".join(str(part) for part in detail["loc"]) or "parameters"
            own = (detail.get("ctx") or {}).get("error")
            message = str(own) if isinstance(own, Exception) else f"{path}: {detail['msg']}"
            if not isinstance(own, Exception):
                message += f", got {detail['input']!r}"
            problems.append(f"{message} (in {source_of(path, sources)})")
        return problems
    except UserError as error:  # a section's own check of another type (tune)
        return [error.format_message()]
    return []


def warn_deprecated(sources: list[tuple[str, Mapping[str, Any]]]) -> None:
    for name, tree in sources:
        for path in set(set_paths(tree)) & set(DEPRECATED):
            message = (
                f"parameter {path} (in {name}) is deprecated and will be removed: set "
                f"{DEPRECATED[path]} instead"
            )
            warnings.warn(message, DeprecationWarning, stacklevel=2)
            logger.warning(message)


class ParameterKeysHook:
    """Refuses a run whose parameter files or ``--params`` hold a key the schema lacks, or a
    value its section class refuses (one line each, naming the key and the file)."""

    @hook_impl(tryfirst=True)
    def after_context_created(self, context) -> None:
        loader = context.config_loader
        conf = Path(loader.conf_source)
        if not conf.is_dir():  # a packaged (archived) configuration: nothing to read here
            return
        patterns = loader.config_patterns["parameters"]
        known = known_keys()
        references = {
            match
            for path in conf.rglob("*")
            if path.is_file() and path.suffix in CONFIG_SUFFIXES
            for match in RUNTIME_PARAMS_REFERENCE.findall(path.read_text())
        }
        merge_keys(known, dotted_tree(references))

        sources: list[tuple[str, Mapping[str, Any]]] = []
        run_env = context.env or loader.default_run_env
        for env in dict.fromkeys([loader.base_env, run_env]):
            if env:
                for path in config_files(conf / env, patterns):
                    sources.append((str(path.relative_to(conf.parent)), read_tree(path)))
        sources.append(("--params", loader.runtime_params or {}))

        problems = check_keys(known, sources)
        if problems:
            raise UserError(
                "; ".join(problems)
                + ". The known parameters are those of ped_pipeline.schema (docs/runs.md)"
            )
        problems = value_problems(loader["parameters"], sources)
        if problems:
            raise UserError("; ".join(problems))
        warn_deprecated(sources)
