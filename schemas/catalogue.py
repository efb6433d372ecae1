"""Generate the message catalogue (markdown) and JSON Schemas from the models, never by hand.

    python -m schemas.catalogue > docs/messages.md
    python -m schemas.catalogue --jsonschema docs/schemas     # one <Model>.json per message
"""

from __future__ import annotations

import argparse
import inspect
import json
import sys
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal, Union, cast

from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from schemas import base, messages
from schemas.topics import PREFIX, TOPICS, status_topic

_BOUNDS = (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<"))


def _flatten(annotation: Any, metadata: list) -> tuple[Any, list]:
    while typing.get_origin(annotation) is Annotated:
        annotation, *extra = typing.get_args(annotation)
        metadata = [*metadata, *extra]
    flat: list = []
    for item in metadata:
        flat.extend(item.metadata if isinstance(item, FieldInfo) else [item])
    return annotation, flat


def type_text(annotation: Any, metadata: list | None = None) -> str:
    """A short human reading of an annotation: ``list[float 0..6.5] (16)``, ``int >= 0 | None``."""
    annotation, meta = _flatten(annotation, list(metadata or []))
    origin = typing.get_origin(annotation)
    if origin in (Union, types.UnionType):
        return " | ".join(type_text(arg) for arg in typing.get_args(annotation))
    if annotation is type(None):
        return "None"
    if origin is Literal:
        return " | ".join(json.dumps(v) for v in typing.get_args(annotation))
    if origin is list:
        text = f"list[{type_text(typing.get_args(annotation)[0])}]"
    elif origin is dict:
        key, value = typing.get_args(annotation)
        text = f"map[{type_text(key)} → {type_text(value)}]"
    elif inspect.isclass(annotation):
        text = annotation.__name__
    else:
        text = str(annotation)
    bounds = {attr: getattr(m, attr) for m in meta for attr, _ in _BOUNDS if getattr(m, attr, None) is not None}
    if bounds.get("le") == base.MAX_COUNT:  # the int64 cap of every count, not a real limit
        del bounds["le"]
    if "ge" in bounds and "le" in bounds:
        limits = [f"in [{bounds['ge']}, {bounds['le']}]"]
    else:
        limits = [f"{sign} {bounds[attr]}" for attr, sign in _BOUNDS if attr in bounds]
    lengths = {attr: getattr(m, attr) for m in meta for attr in ("min_length", "max_length")
               if getattr(m, attr, None) is not None}
    patterns = [m.pattern for m in meta if getattr(m, "pattern", None)]
    if limits:
        text += " " + ", ".join(limits)
    if lengths:
        low, high = lengths.get("min_length"), lengths.get("max_length")
        size = f"{low}" if low == high else f"{low or 0}..{high if high is not None else ''}"
        text += f" (len {size})"
    if patterns:
        text += f" `{patterns[0]}`"
    return text


def _doc(model: type[BaseModel]) -> str:
    """The docstring as markdown paragraphs (reST ``code`` becomes `code`)."""
    paragraphs = inspect.cleandoc(model.__doc__ or "").split("\n\n")
    return "\n\n".join(" ".join(p.split()) for p in paragraphs).replace("``", "`").replace(":class:", "")


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def models() -> list[type[BaseModel]]:
    """Every model of the contract: the header and its parts first, then the messages in file order."""
    found: list[type[BaseModel]] = [base.Header, base.Pose2D, base.Point2D]
    for _, cls in sorted(inspect.getmembers(messages, inspect.isclass),
                         key=lambda kv: inspect.getsourcelines(kv[1])[1]):
        if issubclass(cls, base.StrictModel) and cls.__module__ == messages.__name__:
            found.append(cls)
    return found


def markdown() -> str:
    out = ["# Message catalogue",
           "",
           "Generated from the pydantic models by `python -m schemas.catalogue > docs/messages.md`; do not edit.",
           (f"Schema version {base.SCHEMA_VERSION}. Every model is strict: no coercion, no unknown fields, "
            "floats must be finite (NaN and infinity are rejected), ints fit in int64; "
            "a violation is rejected with an error naming the field."),
           "",
           "## Key expressions",
           "",
           "| key | kind | carries | reply | who |",
           "|---|---|---|---|---|"]
    for topic in (*TOPICS, status_topic("<service>")):
        kind = "query" if topic.reply else "pub/sub"
        reply = topic.reply.__name__ if topic.reply else ""
        out.append(f"| `{PREFIX}/<robot>/{topic.name}` | {kind} | {topic.model.__name__} | {reply} | {topic.doc} |")
    out.append(f"| `{PREFIX}/<robot>/alive/<service>` | liveliness token | — | — | every service while it runs |")
    out += ["", "## Models", ""]
    for model in models():
        out += [f"### {model.__name__}", "", _doc(model), "", "| field | type | default |", "|---|---|---|"]
        for name, field in model.model_fields.items():
            default = "required" if field.default is PydanticUndefined else f"`{field.default!r}`"
            if field.default_factory is not None:
                # the messages' factories take no argument (list, dict, a model), none the validated data
                default = f"`{cast('Callable[[], Any]', field.default_factory)()!r}`"
            out.append(f"| `{name}` | {_cell(type_text(field.annotation, field.metadata))} | {_cell(default)} |")
        out.append("")
    return "\n".join(out)


def write_jsonschemas(directory: Path) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for model in models():
        path = directory / f"{model.__name__}.json"
        path.write_text(json.dumps(model.model_json_schema(), indent=2) + "\n")
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jsonschema", type=Path, metavar="DIR", help="write one JSON Schema per model into DIR")
    args = parser.parse_args(argv)
    if args.jsonschema is not None:
        for path in write_jsonschemas(args.jsonschema):
            print(path)
        return 0
    sys.stdout.write(markdown() + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
