"""A service's constants from the command line: ``--extra <prefix>.<field>=<value>`` onto its config dataclass.

Every service reads its own entries of ``ServiceOptions.extra`` (``sim.``, ``sensing.``, ``evaluator.``,
``safety.``, ``learner.``) the same way: values are JSON (``0.5``, ``3``, ``true``, ``null``; ``none``
is null too), an unknown field under the service's prefix or a value of the wrong kind is a one-line
``ValueError`` naming the known fields, and a nested config is reached with a dot
(``learner.reflex.margin_m``). Entries of other services are left alone.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, TypeVar

C = TypeVar("C")


def parse_setting(text: str) -> Any:
    """A setting's value as written on a command line: JSON (``0.5``, ``true``, ``null``), ``none``, else the text."""
    if text.strip().lower() == "none":
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _nullable(field: dataclasses.Field) -> bool:
    """The field's annotation admits None (``float | None``)."""
    return "None" in str(field.type)


def _coerce(value: Any, current: Any, nullable: bool) -> tuple[bool, Any]:
    """``(ok, value)``: the value if it is of the current value's kind (an int where a float is wanted is one)."""
    if value is None:
        return nullable, None
    if isinstance(value, bool) or isinstance(current, bool):
        return isinstance(value, bool) and isinstance(current, bool), value
    number = isinstance(value, (int, float))
    if current is None:  # a nullable number now unset (``backward_eta: float | None``): a number sets it again
        return number, value
    if isinstance(current, float):
        return number, float(value) if number else value
    if isinstance(current, int):
        return isinstance(value, int), value
    return type(value) is type(current), value


def with_settings(config: C, settings: dict[str, Any], what: str, prefix: str = "") -> C:
    """``config`` with ``{"<field>": value, "<nested>.<field>": value}`` applied; ``what`` names the service and
    ``prefix`` is how the keys were written, for the error messages."""
    known = {f.name: f for f in dataclasses.fields(config)}
    changes: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for key, value in settings.items():
        head, dot, rest = key.partition(".")
        field = known.get(head)
        inner = field is not None and dataclasses.is_dataclass(getattr(config, head))
        if field is None or inner != bool(dot):
            names = ", ".join(sorted(n for n in known if not dataclasses.is_dataclass(getattr(config, n))))
            raise ValueError(f"unknown {what} setting {prefix + key!r}; known: {names}")
        if inner:
            nested.setdefault(head, {})[rest] = value
            continue
        ok, changes[head] = _coerce(value, getattr(config, head), _nullable(field))
        if not ok:
            raise ValueError(f"{what} setting {prefix + key!r} needs a value like {getattr(config, head)!r}, "
                             f"not {value!r}")
    for head, inner_settings in nested.items():
        changes[head] = with_settings(getattr(config, head), inner_settings, what, f"{prefix}{head}.")
    return dataclasses.replace(config, **changes) if changes else config


def from_extra(config: C, extra: dict[str, str], what: str, prefix: str) -> C:
    """``config`` with the entries of ``extra`` that start with ``prefix`` (``"sim."``), read by :func:`parse_setting`."""
    return with_settings(config, {key[len(prefix):]: parse_setting(raw) for key, raw in extra.items()
                                  if key.startswith(prefix)}, what, prefix)
