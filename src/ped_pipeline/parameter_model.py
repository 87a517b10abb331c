"""How a parameter section becomes settings: one pydantic dataclass per section, one constructor.

A settings class is declared with :func:`section`: a pydantic v2 dataclass (its fields are the
section's keys, with their types, defaults and descriptions) that refuses unknown keys
(``extra="forbid"``) and checks its values when it is built, directly or with its one
constructor from parameters, ``Settings.from_params(mapping)`` (:func:`from_params`). Every problem becomes one line naming the key (:class:`ParameterError`); a
class's own check (``__post_init__``) keeps its error type. ``ped_pipeline.schema`` lists every
section; the pre-run check (``hooks/parameters.py``) derives the known keys from these classes with
:func:`key_tree`.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import types
import typing
from collections.abc import Callable, Mapping
from typing import Annotated, Any, TypeVar, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, TypeAdapter, ValidationError
from pydantic.dataclasses import dataclass as pydantic_dataclass
from pydantic_core import ArgsKwargs

T = TypeVar("T")
SECTION_CONFIG = ConfigDict(extra="forbid", arbitrary_types_allowed=True)
UNKNOWN_KEY_ERRORS = ("extra_forbidden", "unexpected_keyword_argument")


class ParameterError(ValueError):
    """A parameter key the section does not have, or a value of the wrong type: names the key."""


def unknown_key_message(path: str, match: str | None, source: str | None = None) -> str:
    """``unknown parameter a.b: did you mean a.c? (in FILE)``: the one wording of an unknown key."""
    hint = f": did you mean {match}?" if match else ""
    return f"unknown parameter {path}{hint}" + (f" (in {source})" if source else "")


def section(
    where: str, *, frozen: bool = True, error: type[Exception] = ParameterError
) -> Callable[[type[T]], type[T]]:
    """Declare the settings class of the parameter section ``where`` (``"reachability.physics"``).

    Built directly or by :func:`from_params`, a problem raises one line naming the key: a check of
    the class's own (``__post_init__``) raises its error as it is, any other problem an ``error``
    (a :class:`ParameterError`, or the domain's own type)."""

    def declare(cls: type[T]) -> type[T]:
        model = pydantic_dataclass(cls, frozen=frozen, config=SECTION_CONFIG)
        model.__section__ = where
        model.__section_error__ = error
        validated_init = model.__init__

        @functools.wraps(validated_init)
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            try:
                validated_init(self, *args, **kwargs)
            except ValidationError as problem:
                raise one_line(problem, model) from None

        model.__init__ = __init__
        if "from_params" not in cls.__dict__:
            model.from_params = classmethod(from_params)
        return model

    return declare


def from_params(cls: type[T], params: Mapping[str, Any] | T | None) -> T:
    """``cls`` from its section's parameters (``None``: the defaults; settings already built are
    returned as they are); errors as :func:`section`."""
    if isinstance(params, cls):
        return params
    try:
        return TypeAdapter(cls).validate_python(dict(params or {}))
    except ValidationError as error:
        raise one_line(error, cls) from None


def keyword_inputs(data: Any, change: Callable[[dict[str, Any]], dict[str, Any]]) -> Any:
    """A ``model_validator(mode="before")`` input with ``change`` applied to its keywords (built
    directly: pydantic's ``ArgsKwargs``; from parameters: the mapping)."""
    if isinstance(data, ArgsKwargs):
        return ArgsKwargs(data.args, change(dict(data.kwargs or {})))
    return change(dict(data)) if isinstance(data, Mapping) else data


def without_nulls(data: Any) -> Any:
    """``key: null`` read as "the default" (the sections where the YAML may say so)."""
    return keyword_inputs(data, lambda kw: {k: v for k, v in kw.items() if v is not None})


def one_line(error: ValidationError, cls: type) -> Exception:
    """The exception to raise for ``error`` of section class ``cls``: the class's own error when
    its check failed, else a :class:`ParameterError` naming each key."""
    where = getattr(cls, "__section__", cls.__name__)
    known = key_tree(cls)
    problems = []
    for detail in error.errors():
        loc = [str(part) for part in detail["loc"]]
        path = ".".join([where, *loc])
        own = (detail.get("ctx") or {}).get("error")
        if detail["type"] in UNKNOWN_KEY_ERRORS:
            siblings = _subtree(known, loc[:-1])
            match = difflib.get_close_matches(loc[-1], list(siblings), n=1, cutoff=0.6)
            parent = ".".join([where, *loc[:-1]])
            problems.append(unknown_key_message(path, f"{parent}.{match[0]}" if match else None))
        elif isinstance(own, Exception):
            if type(own) is not ValueError and len(error.errors()) == 1:
                return own  # the class's own error type (e.g. SettingsError), message unchanged
            problems.append(str(own))
        else:
            problems.append(f"{path}: {detail['msg']}, got {detail['input']!r}")
    return getattr(cls, "__section_error__", ParameterError)("; ".join(problems))


def _subtree(tree: Mapping[str, Any], path: list[str]) -> Mapping[str, Any]:
    for key in path:
        tree = tree.get(key) if isinstance(tree.get(key), Mapping) else {}
    return tree


def _unwrap(annotation: Any) -> Any:
    """``Annotated[X, ...]`` → X; ``X | None`` → X (a union of one type and None)."""
    while get_origin(annotation) is Annotated:
        annotation = get_args(annotation)[0]
    if get_origin(annotation) is Union or isinstance(annotation, types.UnionType):
        members = [a for a in get_args(annotation) if a is not type(None)]
        if len(members) == 1:
            return _unwrap(members[0])
    return annotation


def key_tree(annotation: Any) -> dict[str, Any] | None:
    """The keys a section class (or field type) takes, as a tree: a nested section is a dict of
    its keys, a mapping typed ``dict[str, ...]`` is free-form (``{}``: any key), a leaf
    value is ``None``."""
    annotation = _unwrap(annotation)
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return {name: key_tree(field.annotation) for name, field in annotation.model_fields.items()}
    if hasattr(annotation, "__pydantic_fields__"):
        return {
            field.alias or name: key_tree(field.annotation)
            for name, field in annotation.__pydantic_fields__.items()
        }
    if dataclasses.is_dataclass(annotation):
        hints = _dataclass_hints(annotation)
        return {f.name: key_tree(hints.get(f.name)) for f in dataclasses.fields(annotation)}
    origin = get_origin(annotation) or annotation
    if isinstance(origin, type) and issubclass(origin, Mapping):
        return {}
    return None


def _dataclass_hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls, include_extras=True)
    except (NameError, TypeError):
        return {}
