"""A service's constants: typed, bounded configurations, and ``--extra <prefix>.<field>=<value>`` onto them.

A configuration is a frozen dataclass whose annotations carry the bounds (``NonNegative``, ``Fraction``,
``Literal[...]``, ...). :func:`settings` makes it a pydantic dataclass that refuses unknown keys, values of
the wrong kind (strict: ``1`` is no bool, ``2.5`` no int, an int is a float where one is wanted) and values
out of range, whoever builds it: the code, a checkpoint's ``from_dict`` or the command line.

Every service reads its own entries of ``ServiceOptions.extra`` (``sim.``, ``sensing.``, ``evaluator.``,
``safety.``, ``learner.``) the same way (:func:`from_extra`): values are JSON (``0.5``, ``3``, ``true``,
``null``; ``none`` is null too), a nested config is reached with a dot (``learner.reflex.margin_m``), and
a bad entry is a one-line ``ValueError`` that names the key as written, the range it needs and the known
keys nearest to it. Entries of other services are left alone. Plain dataclasses work too: their fields are
checked against their annotations the same way.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import json
import typing
from typing import TYPE_CHECKING, Annotated, Any, TypeVar, cast, dataclass_transform

from pydantic import ConfigDict, Field, TypeAdapter, ValidationError
from pydantic.dataclasses import dataclass as _pydantic_dataclass
from pydantic.errors import PydanticInvalidForJsonSchema

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T")  # a class that :func:`settings` makes a configuration
C = TypeVar("C", bound="DataclassInstance")  # a configuration: a dataclass instance

# -- bounded types for the configurations' annotations -------------------------------------------------
NonNegative = Annotated[float, Field(ge=0.0)]
Positive = Annotated[float, Field(gt=0.0)]
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]
NonPositive = Annotated[float, Field(le=0.0)]
Count = Annotated[int, Field(ge=0)]
PositiveCount = Annotated[int, Field(ge=1)]
HalfTurnDeg = Annotated[float, Field(ge=0.0, le=180.0)]  # an angle off a direction, either side
QuarterTurnDeg = Annotated[float, Field(ge=0.0, le=90.0)]

#: What every configuration refuses: unknown keys, loose kinds, NaN and infinities.
STRICT = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field, Field))
def settings(cls: type[T]) -> type[T]:
    """``cls`` (annotations with bounds) as a frozen pydantic dataclass with :data:`STRICT` validation.
    Attribute access, ``dataclasses.replace`` (which validates again) and ``asdict`` work as for any
    dataclass."""
    # pydantic's own stub types the result as a bare PydanticDataclass; it is ``cls`` made a dataclass
    return cast("type[T]", _pydantic_dataclass(frozen=True, config=STRICT)(cls))


# -- reading values ------------------------------------------------------------------------------------
def parse_setting(text: str) -> Any:
    """A setting's value as written on a command line: JSON (``0.5``, ``true``, ``null``), ``none``, else the text."""
    if text.strip().lower() == "none":
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls, include_extras=True)


@functools.cache
def _adapter(cls: type, name: str) -> TypeAdapter:
    return TypeAdapter(_hints(cls)[name], config=ConfigDict(strict=True, allow_inf_nan=False))


def _describe(schema: dict) -> str:
    """``{"type": "number", "minimum": 0, "maximum": 1}`` -> ``a number in [0, 1]``."""
    if "anyOf" in schema:
        return " or ".join(_describe(s) for s in schema["anyOf"])
    if "enum" in schema or "const" in schema:
        return "one of " + ", ".join(json.dumps(v) for v in schema.get("enum", [schema.get("const")]))
    kind = schema.get("type")
    if kind == "array" and "prefixItems" in schema:  # a tuple of fixed length
        return f"a list of {len(schema['prefixItems'])}, each {_describe(schema['prefixItems'][0])}"
    nouns: dict[str | None, str] = {"number": "a number", "integer": "an integer", "boolean": "true or false",
                                    "string": "text", "null": "null", "array": "a list"}
    noun = nouns.get(kind, f"a {kind}")
    low = (">=", schema["minimum"]) if "minimum" in schema else (">", schema.get("exclusiveMinimum"))
    high = ("<=", schema["maximum"]) if "maximum" in schema else ("<", schema.get("exclusiveMaximum"))
    if low[1] is not None and high[1] is not None:
        left, right = ("[" if low[0] == ">=" else "("), ("]" if high[0] == "<=" else ")")
        return f"{noun} in {left}{low[1]:g}, {high[1]:g}{right}"
    bounds = [f"{op} {bound:g}" for op, bound in (low, high) if bound is not None]
    return " ".join([noun, *bounds])


def value_range(cls: type, name: str) -> str:
    """What field ``name`` of ``cls`` accepts, in words: ``a number >= 0``, ``one of "skip", "learn"``."""
    try:
        return _describe(_adapter(cls, name).json_schema())
    except PydanticInvalidForJsonSchema:  # no JSON Schema (a callable, say): the annotation is the best we have
        return str(_hints(cls)[name])


def nearest(key: str, known: list[str], prefix: str = "", rest: str = "") -> str:
    """``did you mean 'sim.ir_noise'? `` for the known names most like ``key`` (difflib, on the names without
    the prefix, which would make every key look alike), or nothing; ``rest`` follows a nested config's name."""
    close = difflib.get_close_matches(key, known, n=3, cutoff=0.7)
    return f"did you mean {' or '.join(repr(prefix + c + rest) for c in close)}? " if close else ""


def check_value(cls: type, name: str, value: Any, key: str, what: str, current: Any = dataclasses.MISSING) -> Any:
    """``value`` as field ``name`` of ``cls`` wants it (an int made a float where one is wanted), or a
    one-line ValueError naming ``key``, the range and the value."""
    try:
        return _adapter(cls, name).validate_python(value)
    except ValidationError:
        wanted = value_range(cls, name)
        wanted = wanted if current is dataclasses.MISSING else f"a value like {current!r} ({wanted})"
        raise ValueError(f"{what} setting {key!r} needs {wanted}, not {value!r}") from None


def _is_config(value: Any) -> bool:
    return dataclasses.is_dataclass(value) and not isinstance(value, type)


def with_settings(config: C, settings: dict[str, Any], what: str, prefix: str = "") -> C:
    """``config`` with ``{"<field>": value, "<nested>.<field>": value}`` applied; ``what`` names the service and
    ``prefix`` is how the keys were written, for the error messages."""
    cls = type(config)
    names = [f.name for f in dataclasses.fields(config)]
    plain = sorted(n for n in names if not _is_config(getattr(config, n)))
    changes: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for key, value in settings.items():
        head, dot, rest = key.partition(".")
        inner = head in names and _is_config(getattr(config, head))
        if head not in names or inner != bool(dot):
            hint = nearest(head, [n for n in names if n not in plain], prefix, f".{rest}") if dot else \
                nearest(key, plain, prefix)
            raise ValueError(f"unknown {what} setting {prefix + key!r}; {hint}"
                             f"known: {', '.join(plain)}")
        if inner:
            nested.setdefault(head, {})[rest] = value
        else:
            changes[head] = check_value(cls, head, value, prefix + key, what, getattr(config, head))
    for head, inner_settings in nested.items():
        changes[head] = with_settings(getattr(config, head), inner_settings, what, f"{prefix}{head}.")
    if not changes:
        return config
    try:
        return dataclasses.replace(config, **changes)
    except ValidationError as exc:  # a rule over several fields
        raise ValueError(f"{what} settings {sorted(prefix + k for k in changes)}: "
                         f"{exc.errors()[0]['msg']}") from None


def from_extra(config: C, extra: dict[str, str], what: str, prefix: str) -> C:
    """``config`` with the entries of ``extra`` that start with ``prefix`` (``"sim."``), read by :func:`parse_setting`."""
    return with_settings(config, {key[len(prefix):]: parse_setting(raw) for key, raw in extra.items()
                                  if key.startswith(prefix)}, what, prefix)
