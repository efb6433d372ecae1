"""Service settings from ``--extra <prefix>.<field>=<value>`` (runtime/settings.py), one rule for every service."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from runtime.settings import from_extra, parse_setting, with_settings
from services.evaluator.core import EvaluatorConfig
from services.learner.config import LearnerConfig
from services.safety.config import SafetyConfig
from services.sensing.core import SensingConfig
from services.simulator.config import SimConfig


@dataclass(frozen=True)
class Inner:
    width: float = 1.0


@dataclass(frozen=True)
class Demo:
    rate: float = 0.5
    count: int = 3
    on: bool = False
    name: str = "a"
    limit: float | None = None
    inner: Inner = field(default_factory=Inner)


def test_values_are_json_or_none_or_text():
    assert [parse_setting(t) for t in ("0.5", "3", "true", "null", "None", "abc", '"x"')] == \
        [0.5, 3, True, None, None, "abc", "x"]


def test_a_value_must_be_of_the_fields_kind_and_an_int_is_a_float_where_one_is_wanted():
    demo = with_settings(Demo(), {"rate": 2, "count": 4, "on": True, "name": "b", "inner.width": 3}, "demo")
    assert demo == Demo(rate=2.0, count=4, on=True, name="b", inner=Inner(width=3.0))
    assert isinstance(demo.rate, float) and isinstance(demo.inner.width, float)
    for key, value in (("count", 2.5), ("on", 1), ("rate", "fast"), ("count", True), ("rate", None)):
        with pytest.raises(ValueError, match=f"demo setting 'demo.{key}' needs a value like"):
            with_settings(Demo(), {key: value}, "demo", "demo.")


def test_a_nullable_field_takes_none_and_then_a_number_again():
    unset = with_settings(Demo(limit=2.0), {"limit": None}, "demo")
    assert unset.limit is None and with_settings(unset, {"limit": 4}, "demo").limit == 4


def test_an_unknown_field_names_the_known_ones_and_the_key_as_written():
    with pytest.raises(ValueError, match=r"unknown demo setting 'demo.rat'; known: count, limit, name, on, rate$"):
        from_extra(Demo(), {"demo.rat": "1"}, "demo", "demo.")
    with pytest.raises(ValueError, match="unknown demo setting 'demo.inner.depth'; known: width"):
        from_extra(Demo(), {"demo.inner.depth": "1"}, "demo", "demo.")
    with pytest.raises(ValueError, match="unknown demo setting 'demo.inner'"):
        from_extra(Demo(), {"demo.inner": "1"}, "demo", "demo.")


def test_only_the_services_own_entries_are_read():
    extra = {"demo.count": "7", "other.count": "not even a number"}
    assert from_extra(Demo(), extra, "demo", "demo.") == Demo(count=7)
    assert from_extra(Demo(), {}, "demo", "demo.") == Demo()


@pytest.mark.parametrize("read, prefix, field_name, raw, expected", [
    (SimConfig.from_extra, "sim.", "turret_max_rate_dps", "none", None),
    (SensingConfig.from_extra, "sensing.", "goal_scale_m", "4", 4.0),
    (EvaluatorConfig.from_extra, "evaluator.", "stop_cost", "0.8", 0.8),
    (SafetyConfig.from_extra, "safety.", "stop_when_learner_lost", "false", False),
    (LearnerConfig.from_extra, "learner.", "escape_steps", "3", 3),
])
def test_every_service_reads_its_settings_the_same_way(read, prefix, field_name, raw, expected):
    assert getattr(read({prefix + field_name: raw, "elsewhere.x": "1"}), field_name) == expected
    with pytest.raises(ValueError, match=f"unknown .* setting '{prefix}no_such_field'; known: .*{field_name}"):
        read({prefix + "no_such_field": "1"})


@pytest.mark.parametrize("config, field_name, value", [(SimConfig(), "ir_noise", 0.0),
                                                        (LearnerConfig(), "borrow_margin", 2.5)])
def test_a_config_with_overrides_applies_typed_values_and_names_unknown_fields(config, field_name, value):
    assert getattr(config.with_overrides({field_name: value}), field_name) == value
    with pytest.raises(ValueError, match=f"unknown .* setting 'no_such_field'; known: .*{field_name}"):
        config.with_overrides({"no_such_field": 1})
