"""XML settings files, validated with line numbers.

A small schema language shared by every settings file (model, render):
each element lists its attributes with a type, and its allowed children.
Errors name the file, the line, the element and, for a misspelt name, the
nearest valid one::

    model.xml:4: unknown attribute 'amplitdue' on <layer>; did you mean 'amplitude'?
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import os
import xml.parsers.expat
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from ._core import IoError, ParseError

__all__ = ["Node", "parse_xml", "Parser", "Schema", "validate", "float_attr", "int_attr",
           "bool_attr", "vec3_attr", "str_attr", "choice_attr"]


@dataclasses.dataclass
class Node:
    tag: str
    attrs: Dict[str, str]
    line: int
    children: List["Node"]
    text: str = ""


def parse_xml(path: str) -> Node:
    """Parse an XML file into Nodes that remember their line numbers."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        raise IoError(f"{path}: no such file") from None
    except OSError as e:
        raise IoError(f"{path}: cannot read ({e.strerror})") from None
    if not data.strip():
        raise ParseError(f"{path}: empty settings file")
    parser = xml.parsers.expat.ParserCreate()
    stack: List[Node] = []
    root: List[Node] = []

    def start(tag, attrs):
        node = Node(tag, dict(attrs), parser.CurrentLineNumber, [])
        (stack[-1].children if stack else root).append(node)
        stack.append(node)

    def end(tag):
        stack.pop()

    def chars(text):
        if stack:
            stack[-1].text += text

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    try:
        parser.Parse(data, True)
    except xml.parsers.expat.ExpatError as e:
        raise ParseError(f"{path}:{e.lineno}: malformed XML ({xml.parsers.expat.ErrorString(e.code)})") from None
    return root[0]


# ---- attribute types -------------------------------------------------------

Parser = Callable[[str], Any]


def float_attr(min: Optional[float] = None, max: Optional[float] = None,
               min_exclusive: bool = False) -> Parser:
    def parse(s: str) -> float:
        try:
            v = float(s)
        except ValueError:
            raise ValueError(f"'{s}' is not a number") from None
        if not math.isfinite(v):
            raise ValueError(f"'{s}' is not a finite number")
        if min is not None and (v < min or (min_exclusive and v <= min)):
            raise ValueError(f"{v:g} must be {'>' if min_exclusive else '>='} {min:g}")
        if max is not None and v > max:
            raise ValueError(f"{v:g} must be <= {max:g}")
        return v
    return parse


def int_attr(min: Optional[int] = None, max: Optional[int] = None) -> Parser:
    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            raise ValueError(f"'{s}' is not an integer") from None
        if min is not None and v < min:
            raise ValueError(f"{v} must be >= {min}")
        if max is not None and v > max:
            raise ValueError(f"{v} must be <= {max}")
        return v
    return parse


def bool_attr() -> Parser:
    def parse(s: str) -> bool:
        t = s.strip().lower()
        if t in ("1", "true", "yes", "on"):
            return True
        if t in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"'{s}' is not a boolean (true/false)")
    return parse


def vec3_attr() -> Parser:
    def parse(s: str) -> Tuple[float, float, float]:
        parts = s.replace(",", " ").split()
        if len(parts) != 3:
            raise ValueError(f"'{s}' is not three numbers")
        out = []
        for p in parts:
            try:
                v = float(p)
            except ValueError:
                raise ValueError(f"'{s}' is not three numbers") from None
            if not math.isfinite(v):
                raise ValueError(f"'{s}' has a non-finite number")
            out.append(v)
        return tuple(out)
    return parse


def str_attr() -> Parser:
    return lambda s: s


def choice_attr(*choices: str) -> Parser:
    def parse(s: str) -> str:
        if s not in choices:
            near = difflib.get_close_matches(s, choices, n=1)
            hint = f"; did you mean '{near[0]}'?" if near else f" (one of {', '.join(choices)})"
            raise ValueError(f"'{s}' is not valid{hint}")
        return s
    return parse


@dataclasses.dataclass
class Schema:
    """An element: its typed attributes and its allowed children."""
    attrs: Dict[str, Parser]
    children: Dict[str, "Schema"] = dataclasses.field(default_factory=dict)
    repeat: bool = False  # may appear more than once under its parent


def _near(name: str, valid: Sequence[str]) -> str:
    near = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.5)
    return f"; did you mean '{near[0]}'?" if near else f" (valid: {', '.join(sorted(valid))})"


def validate(node: Node, schema: Schema, path: str, root_tag: str) -> None:
    """Check names, types and counts; parsed values go to ``node.values``."""
    if node.tag != root_tag:
        raise ParseError(f"{path}:{node.line}: root element is <{node.tag}>, expected <{root_tag}>")
    _validate(node, schema, path)


def _validate(node: Node, schema: Schema, path: str) -> None:
    values = {}
    for name, raw in node.attrs.items():
        if name not in schema.attrs:
            raise ParseError(f"{path}:{node.line}: unknown attribute '{name}' on <{node.tag}>"
                             f"{_near(name, schema.attrs)}")
        try:
            values[name] = schema.attrs[name](raw)
        except ValueError as e:
            raise ParseError(f"{path}:{node.line}: <{node.tag}> {name}: {e}") from None
    node.values = values  # type: ignore[attr-defined]
    seen: Dict[str, int] = {}
    for child in node.children:
        if child.tag not in schema.children:
            raise ParseError(f"{path}:{child.line}: unknown element <{child.tag}> in <{node.tag}>"
                             f"{_near(child.tag, schema.children)}")
        sub = schema.children[child.tag]
        seen[child.tag] = seen.get(child.tag, 0) + 1
        if seen[child.tag] > 1 and not sub.repeat:
            raise ParseError(f"{path}:{child.line}: <{child.tag}> may appear only once in <{node.tag}>")
        _validate(child, sub, path)
