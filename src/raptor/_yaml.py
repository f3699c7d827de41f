"""Line-tracking YAML reading shared by the camera and object-class readers.

The readers work on PyYAML *nodes* (``yaml.compose``) rather than on plain Python values, so that
every validation error can name the 1-based line of the offending key or value. Values are turned
into Python objects with :func:`to_python` only where they are needed.

Tags are not trusted: a mapping is a mapping whatever its tag (OpenCV's ``!!opencv-matrix``
included), and a scalar with an unknown tag is read as its plain-text value. The ``%YAML:1.0``
header that OpenCV's ``FileStorage`` writes is accepted.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml

from raptor.errors import InputError

_RESOLVER = yaml.SafeLoader("")


def line_of(node: yaml.Node) -> int:
    """1-based line on which ``node`` starts."""
    return int(node.start_mark.line) + 1


def read_yaml_node(path: str | Path, what: str) -> yaml.Node:
    """Compose the first document of the YAML file ``path`` into a node tree.

    Args:
        path: File to read.
        what: Human-readable name of the file's role ("camera file", "objects file"), for errors.

    Raises:
        InputError: the file is missing or unreadable, is not valid YAML (with the line of the
            problem) or is empty.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} not found", p)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {what}: {exc}", p) from exc
    if text.startswith("%YAML:"):
        # OpenCV FileStorage header ("%YAML:1.0"), which PyYAML rejects; keep the line count.
        text = "\n" + text.split("\n", 1)[1] if "\n" in text else ""
    try:
        for node in yaml.compose_all(text, Loader=yaml.SafeLoader):
            if node is not None:
                return node
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = int(mark.line) + 1 if mark is not None else None
        problem = exc.problem or exc.context or "syntax error"
        raise InputError(f"malformed YAML in {what}: {problem}", p, line) from exc
    except yaml.YAMLError as exc:
        raise InputError(f"malformed YAML in {what}: {exc}", p) from exc
    raise InputError(f"{what} is empty", p)


def to_python(node: yaml.Node) -> Any:
    """Convert a node tree to plain Python values (dict, list, str, int, float, bool, None)."""
    if isinstance(node, yaml.MappingNode):
        return {to_python(k): to_python(v) for k, v in node.value}
    if isinstance(node, yaml.SequenceNode):
        return [to_python(v) for v in node.value]
    assert isinstance(node, yaml.ScalarNode)
    tag = node.tag
    if tag not in _RESOLVER.yaml_constructors or tag == "tag:yaml.org,2002:timestamp":
        return node.value
    return _RESOLVER.construct_object(node, deep=True)


def mapping_items(
    node: yaml.Node, path: Path, what: str
) -> Iterator[tuple[str, yaml.Node, yaml.Node]]:
    """Yield ``(key, key_node, value_node)`` of a mapping node, rejecting non-mappings and
    duplicate keys."""
    if not isinstance(node, yaml.MappingNode):
        raise InputError(f"{what} must be a mapping", path, line_of(node))
    seen: set[str] = set()
    for key_node, value_node in node.value:
        if not isinstance(key_node, yaml.ScalarNode):
            raise InputError(f"{what}: keys must be plain names", path, line_of(key_node))
        key = str(key_node.value)
        if key in seen:
            raise InputError(f"{what}: duplicate key {key!r}", path, line_of(key_node))
        seen.add(key)
        yield key, key_node, value_node


def is_null(node: yaml.Node) -> bool:
    """True for an explicit YAML null (``~``, ``null`` or an empty value)."""
    return isinstance(node, yaml.ScalarNode) and node.tag == "tag:yaml.org,2002:null"


def scalar_text(node: yaml.Node, path: Path, what: str) -> str:
    """The raw text of a scalar node (no YAML 1.1 bool/number resolution)."""
    if not isinstance(node, yaml.ScalarNode):
        raise InputError(f"{what} must be a single value", path, line_of(node))
    return str(node.value)


def as_float(node: yaml.Node, path: Path, what: str) -> float:
    """A finite float from a scalar node. Accepts ints and numeric strings such as ``1e-5``
    (which YAML 1.1 reads as a string)."""
    if not isinstance(node, yaml.ScalarNode):
        raise InputError(f"{what} must be a number", path, line_of(node))
    value = to_python(node)
    if isinstance(value, bool) or value is None:
        raise InputError(f"{what} must be a number, got {node.value!r}", path, line_of(node))
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(
            f"{what} must be a number, got {node.value!r}", path, line_of(node)
        ) from None
    if not math.isfinite(x):
        raise InputError(f"{what} must be finite, got {node.value!r}", path, line_of(node))
    return x


def as_int(node: yaml.Node, path: Path, what: str) -> int:
    """An integer from a scalar node (a float with an integral value is accepted)."""
    x = as_float(node, path, what)
    if x != int(x):
        raise InputError(f"{what} must be an integer, got {node.value!r}", path, line_of(node))
    return int(x)


def as_float_list(node: yaml.Node, path: Path, what: str) -> list[float]:
    """A flat list of finite floats from a sequence node."""
    if not isinstance(node, yaml.SequenceNode):
        raise InputError(f"{what} must be a list of numbers", path, line_of(node))
    return [as_float(item, path, f"{what}[{i}]") for i, item in enumerate(node.value)]


def as_float_rows(node: yaml.Node, path: Path, what: str) -> list[list[float]]:
    """A list of lists of finite floats (e.g. ``[[x, y, z], ...]``) from a sequence node."""
    if not isinstance(node, yaml.SequenceNode):
        raise InputError(f"{what} must be a list of lists of numbers", path, line_of(node))
    return [as_float_list(row, path, f"{what}[{i}]") for i, row in enumerate(node.value)]
