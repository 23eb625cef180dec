"""YAML files validated by pydantic models, with errors that say file, key path and line.

Shared by the rig file, user sampling schemes and plan files. Hand-written files are
bounded before anything is built from them: at most `MAX_HAND_WRITTEN_BYTES`, and no
YAML anchors or aliases (`&name`, `*name`). An alias lets a few lines expand into
gigabytes (the "billion laughs") or into a structure that contains itself, and a rig
file has no use for either; they are refused from the parser's event stream, before
any node is composed or expanded.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from btfrig.errors import ConfigError

M = TypeVar("M", bound=BaseModel)

MAX_HAND_WRITTEN_BYTES = 1 << 20  # a rig or scheme file is a few kB

# libyaml when present (faster parsing of big files).
_BaseLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_MERGE_TAG = "tag:yaml.org,2002:merge"


class SafeLoader(_BaseLoader):  # type: ignore[misc, valid-type]
    """The safe loader, refusing a key given twice in one mapping.

    PyYAML keeps the last value without a word, so a second `microsteps:` under a joint
    would silently override the first: in the rig file, the one source of truth, that is
    bad input that must be named (file and line), not guessed.
    """

    def construct_mapping(self, node, deep=False):  # noqa: ANN001, ANN201 (PyYAML's signature)
        if isinstance(node, yaml.MappingNode):
            first_line: dict[str, int] = {}
            for key_node, _ in node.value:
                if not isinstance(key_node, yaml.ScalarNode) or key_node.tag == _MERGE_TAG:
                    continue
                if key_node.value in first_line:
                    raise yaml.constructor.ConstructorError(
                        "while constructing a mapping", node.start_mark,
                        f"duplicate key {key_node.value!r} (first given on line {first_line[key_node.value]})",
                        key_node.start_mark,
                    )
                first_line[key_node.value] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


def key_lines(node: yaml.Node | None, prefix: tuple = ()) -> dict[tuple, int]:
    """Map every key path in a composed YAML tree to its 1-based line."""
    lines: dict[tuple, int] = {}
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            path = prefix + (key_node.value,)
            lines[path] = key_node.start_mark.line + 1
            lines.update(key_lines(value_node, path))
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            path = prefix + (i,)
            lines[path] = item.start_mark.line + 1
            lines.update(key_lines(item, path))
    return lines


def dotted(loc: tuple) -> str:
    """('joints', 'S4', 'gear', 'pinion_teeth') -> 'joints.S4.gear.pinion_teeth'; ints as [i]."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _file_keys_only(loc: tuple) -> tuple:
    # Inside a union pydantic adds the member's type name ("Endstop", "function-after[...]")
    # to the location; a technician needs the keys of the file.
    return tuple(
        p for p in loc
        if isinstance(p, int) or not (p[:1].isupper() and p[1:2].islower() or "[" in p)
    )


def validation_message(path: Path, err: ValidationError, lines: dict[tuple, int]) -> str:
    parts = []
    for e in err.errors():
        loc = _file_keys_only(tuple(e["loc"]))
        line = None
        probe = loc
        while probe and line is None:  # a missing key is reported at its parent's line
            line = lines.get(probe)
            probe = probe[:-1]
        where = f"{path}:{line}" if line else f"{path}"
        kind = e["type"]
        if kind == "missing":
            what = "missing key"
        elif kind == "extra_forbidden":
            what = "unknown key"
        else:
            what = e["msg"]
            if "input" in e and kind not in ("value_error", "assertion_error") and not isinstance(e["input"], dict):
                what += f" (got {e['input']!r})"
        parts.append(f"{where}: {dotted(loc)}: {what}")
    return "; ".join(parts)


def _yaml_error(exc: yaml.YAMLError, path: Path, what: str) -> ConfigError:
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        problem = exc.problem or exc.context or "YAML error"
        return ConfigError(f"{path}{line}: YAML syntax error in {what}: {problem}")
    return ConfigError(f"{path}: YAML error in {what}: {exc}")


def _text(raw: bytes, path: Path, what: str) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: {what} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def _refuse_anchors_and_aliases(text: str, path: Path, what: str) -> None:
    """ConfigError at the first anchor or alias, naming its key path and line.

    Walks the parser's events only (no node is composed, nothing is expanded), so a
    file built to explode on expansion costs no more than reading its text.
    """
    # One frame per open collection: [is_mapping, next_is_key, key_or_index].
    stack: list[list] = []
    for event in yaml.parse(text, Loader=SafeLoader):
        if not isinstance(event, yaml.NodeEvent):
            if isinstance(event, yaml.CollectionEndEvent):
                stack.pop()
                _advance(stack)
            continue
        is_key = bool(stack) and stack[-1][0] and stack[-1][1]
        anchor = getattr(event, "anchor", None)
        if isinstance(event, yaml.AliasEvent) or anchor is not None:
            keys = tuple(frame[2] for frame in stack[:-1])
            if stack and not is_key:
                keys += (stack[-1][2],)
            mark = event.start_mark
            kind = f"alias *{anchor}" if isinstance(event, yaml.AliasEvent) else f"anchor &{anchor}"
            raise ConfigError(f"{path}:{mark.line + 1}: {dotted(keys)}: YAML {kind} refused in {what}: "
                              "hand-written files may not use anchors or aliases; write the value out")
        if isinstance(event, yaml.CollectionStartEvent):
            stack.append([isinstance(event, yaml.MappingStartEvent), True, None if isinstance(event, yaml.MappingStartEvent) else 0])
            continue
        if is_key:
            stack[-1][2] = event.value if isinstance(event, yaml.ScalarEvent) else "?"
            stack[-1][1] = False
        else:
            _advance(stack)


def _advance(stack: list[list]) -> None:
    """A value ended in the innermost collection: a mapping expects a key next, a sequence its next item."""
    if not stack:
        return
    frame = stack[-1]
    if frame[0]:
        frame[1] = True
    else:
        frame[2] += 1


def parse_yaml(raw: bytes, path: Path, what: str) -> object:
    """Parse YAML bytes; syntax errors become ConfigError with the line; anchors and aliases are refused."""
    text = _text(raw, path, what)
    try:
        _refuse_anchors_and_aliases(text, path, what)
        return yaml.load(text, Loader=SafeLoader)
    except yaml.YAMLError as exc:
        raise _yaml_error(exc, path, what) from None


def yaml_key_lines(raw: bytes) -> dict[tuple, int]:
    """Key path -> line map of a YAML document that parsed (costly: only for errors)."""
    return key_lines(yaml.compose(raw.decode("utf-8"), Loader=SafeLoader))


def validate_yaml(raw: bytes, path: Path, model: type[M], what: str) -> M:
    """Parse and validate YAML bytes as `model`; every problem is a ConfigError."""
    return _validated(parse_yaml(raw, path, what), raw, path, model, what)


def _validated(data: object, raw: bytes, path: Path, model: type[M], what: str) -> M:
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the {what} must be a mapping of keys, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        # Lines are looked up only now: composing the node tree of a big plan file
        # costs far more than loading it.
        raise ConfigError(validation_message(path, exc, yaml_key_lines(raw))) from None


# --- big files: YAML written as JSON -------------------------------------------------
#
# PyYAML builds every scalar in Python: a plan of the full Bonn set (400 000 scalars)
# takes seconds to read. A JSON document is also a YAML document, so big files are
# written as JSON laid out for reading (one record a line), with floats spelt so that
# YAML 1.1 parsers read them as floats too ("1.0e-05", not "1e-05"). Such a file
# loads through the json module in a fraction of the time and stays valid YAML;
# a hand-written YAML file still loads through PyYAML.


def _scalar(v: object) -> str:
    if isinstance(v, bool) or v is None:
        return json.dumps(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write the non-finite number {v!r}")
        r = repr(v)
        if "e" in r and "." not in r.split("e")[0]:
            r = r.replace("e", ".0e", 1)
        return r
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    raise TypeError(f"cannot write {type(v).__name__}")


def _inline(v: object) -> str:
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))}: {_inline(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_inline(x) for x in v) + "]"
    return _scalar(v)


def dump_json_yaml(data: dict, header_key: str | None = None) -> str:
    """`data` as JSON that YAML reads the same: top-level keys and list items one a line."""
    lines = []
    for k, v in data.items():
        if isinstance(v, list) and v:
            items = ",\n".join("  " + _inline(x) for x in v)
            lines.append(f" {json.dumps(k)}: [\n{items}\n ]")
        else:
            lines.append(f" {json.dumps(k)}: {_inline(v)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def validate_json_or_yaml(raw: bytes, path: Path, model: type[M], what: str) -> M:
    """Like `validate_yaml`, through the json module when the file is JSON."""
    text = _text(raw, path, what)
    try:
        data = json.loads(text)
    except ValueError:
        return validate_yaml(raw, path, model, what)
    return _validated(data, raw, path, model, what)


def read_bytes(path: Path, what: str, *, max_bytes: int = MAX_HAND_WRITTEN_BYTES) -> bytes:
    """The file's bytes, or a ConfigError naming it: unreadable, or larger than `max_bytes`."""
    try:
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    if len(raw) > max_bytes:
        raise ConfigError(f"{path}: {what} is larger than {max_bytes} bytes: refused")
    return raw
