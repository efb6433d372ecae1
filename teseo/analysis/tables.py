"""Plain-text tables for a person at a terminal: ``teseo oracle``, ``teseo eval`` and ``teseo run``'s trials.

Aligned columns with a header and nothing else (no box drawing), so that the output still reads when it
is piped, pasted into an issue or grepped; ``--json`` is there for programs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any


def plural(n: int, noun: str) -> str:
    """``1 trial``, ``2 trials``, ``0 trials``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def cell(value: Any, digits: int = 3) -> str:
    """A value as a table shows it: floats to ``digits`` decimals, None as ``-``."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def key_values(record: Mapping[str, Any], digits: int = 3) -> str:
    """``world            office_corridor`` lines: one key and its value per line, the values aligned."""
    width = max((len(k) for k in record), default=0)
    return "\n".join(f"{key:<{width}}  {cell(value, digits)}" for key, value in record.items())


class Table:
    """Columns of fixed width, right-aligned unless a column is text; :meth:`header` and :meth:`row` give
    one line each, so that rows can be printed as they come (one per trial)."""

    def __init__(self, columns: Sequence[tuple[str, int]], left: Sequence[str] = ()):
        self.columns = list(columns)  # (title, width); a title wider than its width widens the column
        self.left = set(left)

    def _line(self, values: Sequence[str]) -> str:
        parts = []
        for (title, width), value in zip(self.columns, values, strict=False):
            width = max(width, len(title))
            parts.append(f"{value:<{width}}" if title in self.left else f"{value:>{width}}")
        return "  ".join(parts).rstrip()

    def header(self) -> str:
        return self._line([title for title, _ in self.columns])

    def row(self, values: Sequence[Any]) -> str:
        return self._line([v if isinstance(v, str) else cell(v) for v in values])
