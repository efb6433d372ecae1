"""Baseline controllers that stand in for TESEO's learner (issue 6, docs/baselines.md).

Each is a pure, deterministic controller — ``decide(situation, reinforcement) -> direction_deg``
relative to the goal vector, ``reset()`` per trial — on the same 40 inputs the learner sees:

* ``reflexes``: TESEO's basic reflexes alone (the paper's non-learning reactive robot);
* ``apf``: an artificial potential field (Khatib 1986);
* ``vfh``: VFH+ (Ulrich & Borenstein 1998).

:mod:`services.controllers.node` speaks the learner's messages for them;
:func:`make_controller` builds one by name; :func:`services.local_robot.run_controller` runs them on
:class:`services.local_robot.LocalRobot`.
"""

from __future__ import annotations

from collections.abc import Callable

from services.controllers.apf import ApfController
from services.controllers.controller import DEFAULT_SENSING, Controller
from services.controllers.reflex_baseline import ReflexController
from services.controllers.vfh import VfhController
from services.sensing.core import SensingConfig

__all__ = ["Controller", "make_controller"]


Factory = Callable[..., Controller]


def make_controller(name: str, sensing: SensingConfig = DEFAULT_SENSING) -> Controller:
    """The controller called ``name`` ("reflexes", "apf", "vfh") with its frozen default config.

    ``sensing`` is the input coding to decode the ranges with (the sensing service's, if overridden).
    """
    factories: dict[str, Factory] = {"reflexes": ReflexController, "apf": ApfController, "vfh": VfhController}
    try:
        factory = factories[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; baselines: {', '.join(factories)}") from None
    return factory(sensing=sensing)
