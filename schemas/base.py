"""Common pieces of every TESEO message: strict model config and the header.

Validation is strict on purpose: a message that crosses a wifi link or comes
from a hardware bridge is not trusted. Wrong types, NaN/inf, out-of-range
values, unknown fields and unknown schema versions are rejected, and the
pydantic error names the offending field (``ValidationError.errors()[i]["loc"]``).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, StrictInt

#: Bumped whenever a message changes incompatibly; receivers reject any other value.
SCHEMA_VERSION = 1

#: Robot ids are used inside key expressions (``teseo/<robot>/...``), so they
#: must not contain ``/``, ``*``, ``$``, ``#`` or ``?``; and on command lines, so they
#: do not start with ``-`` (argparse reads ``--robot=--`` as no value at all).
ROBOT_ID_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_\-]{0,31}$"

Finite = Annotated[float, Field(allow_inf_nan=False)]
Degrees = Annotated[float, Field(ge=-180.0, le=180.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Unit = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
#: Upper bound = int64 max: msgpack cannot pack larger ints, so a valid model must always encode.
MAX_COUNT = 2**63 - 1
Count = Annotated[int, Field(ge=0, le=MAX_COUNT)]


class StrictModel(BaseModel):
    """Base of every message: strict types, no extras, immutable, finite floats."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)


class Header(StrictModel):
    """Carried by every message (docs/architecture.md, "The message header").

    ``trial`` and ``step`` let every service drop stale, duplicated or
    out-of-sequence messages; ``stamp_ns`` is the sender's monotonic clock,
    used for latency and recording only, never for logic.
    """

    #: a strict int equal to SCHEMA_VERSION (a Literal[1] would let True and 1.0 through: they equal 1)
    schema_version: Annotated[StrictInt, Field(ge=SCHEMA_VERSION, le=SCHEMA_VERSION)] = SCHEMA_VERSION
    robot: Annotated[str, Field(pattern=ROBOT_ID_PATTERN)]
    trial: Count
    step: Count
    stamp_ns: Count = 0


class Pose2D(StrictModel):
    """A planar pose: metres and degrees (theta in [-180, 180], counter-clockwise from +x)."""

    x: Finite
    y: Finite
    theta_deg: Degrees


class Point2D(StrictModel):
    x: Finite
    y: Finite
