"""Configuration files: one way to read and check them, for every kind of file.

Every configuration (scenario, mission file, DACLE, camera, control centre) is declared once, as
a pydantic v2 schema with ``extra="forbid"``: field types, bounds, units and docs live in the
declaration, and an unknown table or key is an error, not a silent default. This module reads
TOML (``tomllib``, or ``tomli`` on Python 3.10) and turns pydantic's located errors into one
line that names the file, the table and the key.

Why pydantic: its errors carry the location of every bad value (``fires[1].radius``), field
docs and bounds sit on the field itself, and it is the most widely used validation library in
Python, so the next person already knows it.

Examples
--------
>>> from pydantic import Field
>>> class Table(StrictModel):
...     radius: float = Field(1.0, gt=0, description="m")
>>> class Doc(StrictModel):
...     fire: Table
>>> _ = Doc.model_rebuild()  # a doctest's classes live in no module: resolve "Table" here
>>> parse_document(Doc, {"fire": {"radius": 2.0}}, "f.toml").fire.radius
2.0
>>> parse_document(Doc, {"fire": {"radus": 2.0}}, "f.toml")
Traceback (most recent call last):
...
comets_core.config.ConfigError: f.toml: fire: unknown key 'radus' (known: radius)
"""

from __future__ import annotations

import sys
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, TypeVar

import pydantic
from pydantic import AllowInfNan, BaseModel, ConfigDict, Field, Strict

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, as the ``tomli`` package
    import tomli as tomllib

__all__ = [
    "STRICT",
    "Count",
    "Flag",
    "Integer",
    "NonNegativeReal",
    "PositiveReal",
    "Real",
    "Text",
    "ConfigError",
    "StrictModel",
    "describe_error",
    "load_document",
    "parse_document",
    "read_toml",
    "tomllib",
]

#: The pydantic configuration of every schema: unknown keys refused (pydantic dataclasses are
#: frozen by their decorator, ``@pydantic.dataclasses.dataclass(frozen=True, config=STRICT)``).
STRICT = ConfigDict(extra="forbid")

Schema = TypeVar("Schema")


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the file, the table and the key."""


class StrictModel(BaseModel):
    """Base of the file schemas: unknown keys refused, instances frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def read_toml(path: str | Path) -> dict[str, Any]:
    """The parsed TOML document at ``path``; :class:`ConfigError` if unreadable or not TOML."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")  # TOML is UTF-8; read_text would use the locale
    except OSError as exc:
        raise ConfigError(f"cannot read {p}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML (not UTF-8: {exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None


def load_document(
    schema: type[Schema], path: str | Path, *, prefix: tuple[str, ...] = ()
) -> Schema:
    """Read the TOML file at ``path`` and validate it against ``schema``."""
    return parse_document(schema, read_toml(path), str(path), prefix=prefix)


def parse_document(
    schema: type[Schema], doc: Any, source: str, *, prefix: tuple[str, ...] = ()
) -> Schema:
    """Validate ``doc`` against ``schema`` (a pydantic model or pydantic dataclass).

    Parameters
    ----------
    schema
        The declaration of the document.
    doc
        The parsed document (a mapping, as TOML gives).
    source
        The file (or other source) named in the error.
    prefix
        Where ``doc`` sits in its file, e.g. ``("dacle",)`` when it is the ``[dacle]`` table.

    Raises
    ------
    ConfigError
        One line per wrong value: ``FILE: table[n].key: reason``.
    """
    try:
        return pydantic.TypeAdapter(schema).validate_python(doc)
    except pydantic.ValidationError as exc:
        lines = [describe_error(schema, err, "", prefix) for err in exc.errors()]
        head = f"{source}: " if source else ""
        raise ConfigError(head + "; ".join(dict.fromkeys(lines))) from None


def describe_error(
    schema: type, err: Mapping[str, Any], source: str, prefix: tuple[str, ...] = ()
) -> str:
    """One pydantic error as ``FILE: table[n].key: reason`` (``n`` counts from 0: the n-th
    table of an array of tables, top to bottom)."""
    loc = tuple(err.get("loc", ()))
    head = f"{source}: " if source else ""
    kind = err.get("type")
    if kind == "unexpected_keyword_argument":  # a dataclass's spelling of extra_forbidden
        kind = "extra_forbidden"
    if kind == "missing_argument":
        kind = "missing"
    if kind in ("extra_forbidden", "missing") and loc:
        table, key = loc[:-1], loc[-1]
        where = f"{_path(prefix + table)}: " if prefix + table else ""
        if kind == "missing":
            if key in _table_fields(schema, table):
                return f"{head}{where}missing table [{_path((*prefix, *table, key))}]"
            return f"{head}{where}missing key {key!r}"
        value = err.get("input")
        is_table = isinstance(value, dict) or (
            isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)
        )
        known = sorted(_fields_of(_model_at(schema, table)))
        hint = f" (known: {', '.join(known)})" if known else ""
        if is_table:
            return f"{head}{where}unknown table [{_path((*prefix, *table, key))}]{hint}"
        return f"{head}{where}unknown key {key!r}{hint}"
    msg = str(err.get("msg", "invalid"))
    msg = msg.removeprefix("Value error, ").removeprefix("Assertion failed, ")
    # a model validator names the key it checks first: "intensity: a 'uv' distractor needs ..."
    key, sep, rest = msg.partition(": ")
    if sep and key in _fields_of(_model_at(schema, loc)):
        loc, msg = (*loc, key), rest
    got = ""
    if isinstance(err.get("input"), (bool, int, float, str)):
        got = f" (got {err['input']!r})"
    where = f"{_path(prefix + loc)}: " if prefix + loc else ""
    return f"{head}{where}{msg}{got}"


def _path(loc: tuple[Any, ...]) -> str:
    """``fires[1].radius`` for ``("fires", 1, "radius")``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _table_fields(schema: type, table: tuple[Any, ...]) -> set[str]:
    """The fields of the table at ``table`` that hold tables (models) themselves."""
    fields = _fields_of(_model_at(schema, table))
    return {name for name, ann in fields.items() if _inner_model(ann) is not None}


def _model_at(schema: type, table: tuple[Any, ...]) -> Any:
    """The model (pydantic model or dataclass) that validates the table at ``table``."""
    cls: Any = schema
    for part in table:
        if isinstance(part, int):
            continue
        fields = _fields_of(cls)
        if part not in fields:
            return None
        cls = _inner_model(fields[part])
        if cls is None:
            return None
    return cls


def _fields_of(cls: Any) -> dict[str, Any]:
    """Field name → annotation of a pydantic model or pydantic dataclass."""
    fields = getattr(cls, "model_fields", None) or getattr(cls, "__pydantic_fields__", None)
    if not fields:
        return {}
    return {name: f.annotation for name, f in fields.items()}


def _inner_model(annotation: Any) -> Any:
    """The model inside ``X``, ``list[X]``, ``tuple[X, ...]``, ``dict[str, X]``, ``X | None``."""
    if _fields_of(annotation):
        return annotation
    origin = typing.get_origin(annotation)
    if origin is None:
        return None
    args = typing.get_args(annotation)
    if origin is dict or origin is Mapping:
        args = args[1:]
    for arg in args:
        if arg is Ellipsis or arg is type(None):
            continue
        found = _inner_model(arg)
        if found is not None:
            return found
    return None


# ----------------------------------------------------------------------------- field types
# TOML gives real booleans, integers and floats: refuse "yes" for a flag or "2" for a number
# rather than guess (pydantic's strict types), and refuse NaN/inf where a value must be finite.

#: A finite real number (an integer is taken as a float).
Real = Annotated[float, Strict(), AllowInfNan(False)]
#: A real number > 0.
PositiveReal = Annotated[float, Strict(), AllowInfNan(False), Field(gt=0)]
#: A real number >= 0.
NonNegativeReal = Annotated[float, Strict(), AllowInfNan(False), Field(ge=0)]
#: An integer (not a boolean, not a float).
Integer = Annotated[int, Strict()]
#: An integer >= 1 (a count, a size).
Count = Annotated[int, Strict(), Field(ge=1)]
#: ``true`` or ``false``.
Flag = Annotated[bool, Strict()]
#: A non-empty string.
Text = Annotated[str, Strict(), Field(min_length=1)]
