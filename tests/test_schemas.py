"""Every message model: valid instances round-trip; malformed payloads are rejected naming the field.

The hypothesis strategies are derived from the models' own annotations and
constraints (types, bounds, lengths, literals, patterns), so a message added to
or changed in ``schemas/`` is covered without touching this file. Each
malformation changes exactly one place of a valid message and checks that
``decode`` raises :class:`DecodeError` whose message starts with
``<Model>.<path of that place>``.
"""

from __future__ import annotations

import inspect
import math
import pathlib
import re
import types
import typing
from collections.abc import Iterator
from typing import Annotated, Any, Literal, Union

import msgpack
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel
from pydantic.fields import FieldInfo

import schemas.messages
from runtime.codec import DecodeError, decode, encode
from schemas import SCHEMA_VERSION, Header, StrictModel

#: Every message that travels alone (it has a header); nested models are covered through them.
MESSAGES = sorted((cls for _, cls in inspect.getmembers(schemas.messages, inspect.isclass)
                   if issubclass(cls, StrictModel) and "header" in cls.model_fields),
                  key=lambda cls: cls.__name__)
UNBOUNDED_LIST_MAX = 3  # keep snapshots small: 3 modules of 3 exemplars is plenty to find bugs

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_catalogue_is_complete():
    names = {cls.__name__ for cls in MESSAGES}
    assert {"Scan", "MotorCommand", "SafetyVerdict", "StepReport", "Situation", "Action", "Reinforcement",
            "TrialControl", "GroundTruth", "LearnerEvent", "LearnerSnapshot", "ServiceStatus"} <= names


# -- reading the models' annotations -------------------------------------------------------------------
class Constraints(typing.NamedTuple):
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    min_len: int | None = None
    max_len: int | None = None
    pattern: str | None = None


def unwrap(annotation: Any, metadata: tuple = ()) -> tuple[Any, Constraints]:
    """Strip ``Annotated`` layers; collect bounds, lengths and patterns from their metadata."""
    found: dict[str, Any] = {}
    items = list(metadata)
    while typing.get_origin(annotation) is Annotated:
        annotation, *extra = typing.get_args(annotation)
        items.extend(extra)
    while items:
        item = items.pop(0)
        if isinstance(item, FieldInfo):
            items.extend(item.metadata)
            continue
        for name, attr in (("ge", "ge"), ("gt", "gt"), ("le", "le"), ("lt", "lt"), ("min_len", "min_length"),
                           ("max_len", "max_length"), ("pattern", "pattern")):
            if getattr(item, attr, None) is not None:
                found[name] = getattr(item, attr)
    return annotation, Constraints(**found)


def is_union(annotation: Any) -> bool:
    return typing.get_origin(annotation) in (Union, types.UnionType)


def field_annotation(field: FieldInfo) -> Any:
    return Annotated[(field.annotation, *field.metadata)] if field.metadata else field.annotation


# -- strategies for valid values ------------------------------------------------------------------------
def strategy_for(annotation: Any) -> st.SearchStrategy:
    base, c = unwrap(annotation)
    origin = typing.get_origin(base)
    if base is type(None):
        return st.none()
    if is_union(base):
        return st.one_of(*(strategy_for(arg) for arg in typing.get_args(base)))
    if origin is Literal:
        return st.sampled_from(typing.get_args(base))
    if inspect.isclass(base) and issubclass(base, BaseModel):
        return model_dicts(base)
    if origin is list:
        (inner,) = typing.get_args(base)
        max_size = c.max_len if c.max_len is not None else UNBOUNDED_LIST_MAX
        return st.lists(strategy_for(inner), min_size=c.min_len or 0, max_size=max_size)
    if origin is dict:
        key, value = typing.get_args(base)
        return st.dictionaries(strategy_for(key), strategy_for(value), max_size=3)
    if base is bool:
        return st.booleans()
    if base is int:
        low = c.ge if c.ge is not None else (c.gt + 1 if c.gt is not None else -(2**63))
        high = c.le if c.le is not None else (c.lt - 1 if c.lt is not None else 2**63 - 1)
        return st.integers(min_value=int(low), max_value=int(high))
    if base is float:
        return st.floats(min_value=c.ge if c.ge is not None else c.gt,
                         max_value=c.le if c.le is not None else c.lt,
                         exclude_min=c.gt is not None, exclude_max=c.lt is not None,
                         allow_nan=False, allow_infinity=False)
    if base is str:
        if c.pattern is not None:
            return st.from_regex(c.pattern, fullmatch=True)
        return st.text(max_size=c.max_len if c.max_len is not None else 20)
    raise NotImplementedError(f"no strategy for {annotation!r}: extend tests/test_schemas.py")


def model_dicts(model: type[BaseModel]) -> st.SearchStrategy[dict]:
    """Plain dicts (as msgpack would deliver them) that ``model`` accepts; optional fields sometimes omitted."""
    required = {n: strategy_for(field_annotation(f)) for n, f in model.model_fields.items() if f.is_required()}
    optional = {n: strategy_for(field_annotation(f)) for n, f in model.model_fields.items()
                if not f.is_required()}
    return st.fixed_dictionaries(required, optional=optional)


def instances(model: type[BaseModel]) -> st.SearchStrategy[BaseModel]:
    return model_dicts(model).map(model.model_validate)


# -- walking a message: every place that one mutation can break ------------------------------------------
Where = tuple[str | int, ...]  # a place in a dumped message: field names and list indexes


def non_none(annotation: Any) -> Any:
    """``X | None`` -> ``X``; anything else unchanged."""
    base, _ = unwrap(annotation)
    if not is_union(base):
        return annotation
    args = [a for a in typing.get_args(base) if a is not type(None)]
    assert len(args) == 1, f"union {base}: extend tests/test_schemas.py"
    return args[0]


def places(value: Any, annotation: Any, path: Where = ()) -> Iterator[tuple[Where, Any]]:
    """Yield (path, annotation) of every value inside ``value`` (a dumped message), depth first.

    The annotation is the declared one (``X | None`` stays so); children are walked with ``X``.
    """
    if path:
        yield path, annotation
    if value is None:
        return
    base, _ = unwrap(non_none(annotation))
    origin = typing.get_origin(base)
    if inspect.isclass(base) and issubclass(base, BaseModel):
        for name, field in base.model_fields.items():
            if name in value:
                yield from places(value[name], field_annotation(field), (*path, name))
    elif origin is list:
        (inner,) = typing.get_args(base)
        for i, item in enumerate(value):
            yield from places(item, inner, (*path, i))
    elif origin is dict:
        _, inner = typing.get_args(base)
        for key, item in value.items():
            yield from places(item, inner, (*path, key))


def model_places(value: dict, model: type[BaseModel], path: Where = ()) -> Iterator[tuple[Where, type[BaseModel]]]:
    """Yield (path, model class) of every nested model dict, the message itself included."""
    yield path, model
    for place, annotation in places(value, model, path):
        base, _ = unwrap(annotation)
        if inspect.isclass(base) and issubclass(base, BaseModel) and place != path:
            yield place, base


def get_at(obj: Any, path: Where) -> Any:
    for part in path:
        obj = obj[part]
    return obj


def set_at(obj: Any, path: Where, value: Any) -> None:
    get_at(obj, path[:-1])[path[-1]] = value


def path_text(model: type[BaseModel], path: Where) -> str:
    return ".".join([model.__name__, *map(str, path)])


def assert_rejected_at(model: type[BaseModel], obj: dict, path: Where) -> DecodeError:
    payload = msgpack.packb(obj, use_bin_type=True)
    with pytest.raises(DecodeError) as info:
        decode(model, payload)
    assert info.value.kind == "invalid"
    assert info.value.detail.startswith(path_text(model, path)), (path, info.value.detail)
    assert path_text(model, path) in str(info.value)
    return info.value


def wrong_values(annotation: Any) -> list[Any]:
    """Values of the wrong *type* for ``annotation`` (strict mode: no coercion, bool is not a number)."""
    nullable = non_none(annotation) is not annotation
    values = [v for v in _wrong_values(non_none(annotation)) if not (nullable and v is None)]
    assert values, annotation
    return values


def _wrong_values(annotation: Any) -> list[Any]:
    base, _ = unwrap(annotation)
    origin = typing.get_origin(base)
    if origin is Literal:
        return [12345, b"bytes", [typing.get_args(base)[0]]]
    if inspect.isclass(base) and issubclass(base, BaseModel):
        return ["text", [1, 2], 3.5]
    if origin is list:
        return ["text", {"k": 1}, 7]
    if origin is dict:
        return [[1, 2], "text", 7]
    if base is bool:
        return [1, "true", 0.0, None]
    if base is int:
        return [1.5, "1", True, None, [1]]
    if base is float:
        return ["1.0", True, None, [1.0]]
    if base is str:
        return [1, b"bytes", None, ["s"]]
    raise NotImplementedError(annotation)


def out_of_range_values(annotation: Any, current: Any) -> list[Any]:
    """Values of the right type that break a bound, a length or a pattern of ``annotation``."""
    if current is None:
        return []
    base, c = unwrap(non_none(annotation))
    bad: list[Any] = []
    if base is int:
        bad += [c.ge - 1] if c.ge is not None else []
        bad += [c.le + 1] if c.le is not None else []
        bad += [int(c.gt)] if c.gt is not None else []
        bad += [int(c.lt)] if c.lt is not None else []
    if base is float:  # the nearest float beyond each bound, and one far beyond
        bad += [math.nextafter(c.ge, -math.inf), c.ge - 1e3] if c.ge is not None else []
        bad += [math.nextafter(c.le, math.inf), c.le + 1e3] if c.le is not None else []
        bad += [float(c.gt)] if c.gt is not None else []
        bad += [float(c.lt)] if c.lt is not None else []
    if typing.get_origin(base) is list and isinstance(current, list):
        if c.max_len is not None:
            bad.append(current + current[:1] * (c.max_len + 1 - len(current)) if current else None)
        if c.min_len:
            bad.append(current[: c.min_len - 1])
    if base is str:
        if c.max_len is not None:
            bad.append("x" * (c.max_len + 1))
        if c.pattern is not None:
            bad.extend(s for s in ("", "has/slash", "star*", "x" * 200) if not re.fullmatch(c.pattern, s))
    return [b for b in bad if b is not None]


# -- the tests ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", MESSAGES, ids=lambda m: m.__name__)
@SETTINGS
@given(data=st.data())
def test_every_message_round_trips_exactly(model, data):
    message = data.draw(instances(model))
    payload = encode(message)
    back = decode(model, payload)
    assert back == message
    assert encode(back) == payload  # same bytes again: nothing is lost or reordered


@pytest.mark.parametrize("model", MESSAGES, ids=lambda m: m.__name__)
@SETTINGS
@given(payload=st.binary(max_size=256))
def test_random_bytes_are_rejected(model, payload):
    with pytest.raises(DecodeError):
        decode(model, payload)


@pytest.mark.parametrize("model", MESSAGES, ids=lambda m: m.__name__)
@SETTINGS
@given(data=st.data())
def test_truncated_payloads_are_rejected_as_not_msgpack(model, data):
    payload = encode(data.draw(instances(model)))
    cut = data.draw(st.integers(min_value=0, max_value=len(payload) - 1))
    with pytest.raises(DecodeError) as info:
        decode(model, payload[:cut])
    assert info.value.kind == "not_msgpack"


@pytest.mark.parametrize("model", MESSAGES, ids=lambda m: m.__name__)
@SETTINGS
@given(data=st.data())
def test_a_wrong_type_anywhere_is_rejected_naming_the_field(model, data):
    obj = data.draw(instances(model)).model_dump()
    path, annotation = data.draw(st.sampled_from(list(places(obj, model))))
    set_at(obj, path, data.draw(st.sampled_from(wrong_values(annotation))))
    assert_rejected_at(model, obj, path)


def may_carry_floats(annotation: Any) -> bool:
    base, _ = unwrap(annotation)
    if base is float:
        return True
    if inspect.isclass(base) and issubclass(base, BaseModel):
        return any(may_carry_floats(field_annotation(f)) for f in base.model_fields.values())
    return any(may_carry_floats(arg) for arg in typing.get_args(base) if arg is not type(None))


WITH_FLOATS = [m for m in MESSAGES if may_carry_floats(m)]


@pytest.mark.parametrize("model", WITH_FLOATS, ids=lambda m: m.__name__)
@SETTINGS
@given(data=st.data())
def test_nan_and_infinity_are_rejected_naming_the_field(model, data):
    obj = data.draw(instances(model)).model_dump()
    floats = [p for p, a in places(obj, model) if isinstance(get_at(obj, p), float)]
    assume(floats)  # only LearnerEvent can come without any float (all its floats are optional)
    path = data.draw(st.sampled_from(floats))
    set_at(obj, path, data.draw(st.sampled_from([math.nan, math.inf, -math.inf])))
    assert_rejected_at(model, obj, path)


@pytest.mark.parametrize("model", MESSAGES, ids=lambda m: m.__name__)
@SETTINGS
@given(data=st.data())
def test_out_of_range_values_are_rejected_naming_the_field(model, data):
    obj = data.draw(instances(model)).model_dump()
    candidates = [(p, bad) for p, a in places(obj, model) for bad in out_of_range_values(a, get_at(obj, p))]
    path, bad = data.draw(st.sampled_from(candidates))  # the header always has bounds (trial >= 0, robot id)
    set_at(obj, path, bad)
    assert_rejected_at(model, obj, path)


@pytest.mark.parametrize("model", MESSAGES, ids=lambda m: m.__name__)
@SETTINGS
@given(data=st.data(), version=st.integers(min_value=-(2**63), max_value=2**63 - 1).filter(
    lambda v: v != SCHEMA_VERSION))
def test_unknown_schema_version_is_rejected(model, data, version):
    obj = data.draw(instances(model)).model_dump()
    obj["header"]["schema_version"] = version
    assert_rejected_at(model, obj, ("header", "schema_version"))


@pytest.mark.parametrize("version", [True, 1.0, "1"])
def test_a_schema_version_that_only_equals_1_is_rejected(version):
    obj = {"robot": "r1", "trial": 0, "step": 0, "schema_version": version}
    assert_rejected_at(Header, obj, ("schema_version",))


@pytest.mark.parametrize("model", MESSAGES, ids=lambda m: m.__name__)
@SETTINGS
@given(data=st.data(), name=st.from_regex(r"[a-z_]{1,12}", fullmatch=True))
def test_unknown_fields_are_rejected_naming_them(model, data, name):
    obj = data.draw(instances(model)).model_dump()
    path, nested = data.draw(st.sampled_from(list(model_places(obj, model))))
    if name in nested.model_fields:
        name = f"{name}_unknown"
    get_at(obj, path)[name] = 1
    assert_rejected_at(model, obj, (*path, name))


@pytest.mark.parametrize("model", MESSAGES, ids=lambda m: m.__name__)
@SETTINGS
@given(data=st.data())
def test_missing_required_fields_are_rejected_naming_them(model, data):
    obj = data.draw(instances(model)).model_dump()
    required = [(*p, name) for p, nested in model_places(obj, model)
                for name, field in nested.model_fields.items() if field.is_required()]
    path = data.draw(st.sampled_from(required))
    del get_at(obj, path[:-1])[path[-1]]
    assert_rejected_at(model, obj, path)


@pytest.mark.parametrize("payload", [msgpack.packb([1, 2]), msgpack.packb(3), msgpack.packb("scan"),
                                     msgpack.packb(None)], ids=["list", "int", "str", "nil"])
def test_a_payload_that_is_not_a_map_is_rejected(payload):
    with pytest.raises(DecodeError) as info:
        decode(schemas.messages.Scan, payload)
    assert info.value.kind == "not_a_map"


def test_non_string_map_keys_and_trailing_bytes_are_rejected():
    with pytest.raises(DecodeError, match="not_msgpack"):
        decode(schemas.messages.Empty, msgpack.packb({1: 2}))
    valid = encode(schemas.messages.Empty(header={"robot": "r1", "trial": 0, "step": 0}))
    with pytest.raises(DecodeError, match="not_msgpack"):
        decode(schemas.messages.Empty, valid + b"\x00")


def test_oversized_payload_is_rejected_before_unpacking():
    with pytest.raises(DecodeError) as info:
        decode(schemas.messages.Scan, b"\x00" * (16 * 1024 * 1024 + 1))
    assert info.value.kind == "too_large"


def test_a_model_of_another_type_is_not_accepted():
    action = schemas.messages.Action(header={"robot": "r1", "trial": 1, "step": 2}, direction_deg=0.0,
                                     source="reflex")
    with pytest.raises(DecodeError, match=r"^invalid: MotorCommand\."):
        decode(schemas.messages.MotorCommand, encode(action))


def test_docs_message_catalogue_is_generated_from_these_models():
    from schemas.catalogue import markdown

    docs = pathlib.Path(__file__).resolve().parent.parent / "docs" / "messages.md"
    assert docs.read_text() == markdown() + "\n", "schemas changed: run `make docs` to regenerate docs/messages.md"
