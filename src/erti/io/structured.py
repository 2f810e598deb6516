"""Parsing YAML, JSON and TOML text with bounds: one clear error, never a hang.

The standard parsers accept what erti must refuse, or fail in ways that are not one
line:

* YAML: brackets nested more than :data:`MAX_FLOW_DEPTH` levels (PyYAML's scanner is
  quadratic in that depth: a 100 kB line of ``[`` would take minutes) are refused
  before parsing; duplicate keys (the last silently wins) are refused; a document whose aliases
  expand to more than :data:`MAX_DOCUMENT_NODES` nodes (an "alias bomb": 366 bytes can
  stand for 10^9 values) is refused before it is walked;
* all three: nesting deeper than the parser's recursion (``RecursionError``) and
  integers of thousands of digits (``ValueError``) become :class:`~erti.errors.ErtiError`.

YAML numbers are read as YAML 1.2 reads them: PyYAML follows YAML 1.1, where ``1e-5``
and ``1.0e5`` (no dot, or no sign in the exponent) are strings, so a setting written so
was refused as "not a number". The loader adds the 1.2 core schema's floats.

Messages are one line: the file, the problem and, for YAML, the line and column.
"""

from __future__ import annotations

import json
import re
import tomllib
from typing import Any

import yaml

from erti.errors import ErtiError

__all__ = ["MAX_DOCUMENT_NODES", "parse_json", "parse_toml", "parse_yaml"]

#: Most values (scalars, lists, mappings, counted with aliases expanded) a YAML document
#: may stand for. A scene of 10 000 walls is about 100 000.
MAX_DOCUMENT_NODES = 1_000_000

_MERGE_TAG = "tag:yaml.org,2002:merge"

#: Deepest nesting of YAML flow collections (``[...]``, ``{...}``) accepted. PyYAML's
#: scanner takes time quadratic in this depth (3000 levels: 2.6 s; 50 000: minutes).
MAX_FLOW_DEPTH = 100


def _flow_depth(text: str) -> int:
    """Deepest nesting of ``[``/``{`` in ``text`` (brackets inside quotes counted too)."""
    import numpy as np

    data = np.frombuffer(text.encode("utf-8", errors="replace"), dtype=np.uint8)
    step = np.zeros(data.size, dtype=np.int64)
    step[(data == ord("[")) | (data == ord("{"))] = 1
    step[(data == ord("]")) | (data == ord("}"))] = -1
    return int(np.cumsum(step).max(initial=0))


#: The YAML 1.2 core schema's floats that YAML 1.1 (PyYAML) reads as strings: an exponent
#: without a dot in the mantissa or without a sign (``1e-5``, ``2E3``, ``1.5e5``).
_FLOAT_1_2 = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$")


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate mapping keys and reads YAML 1.2 floats."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: set = set()
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    duplicate = key in seen
                except TypeError:  # unhashable key: SafeLoader reports it below
                    continue
                if duplicate:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark
                    )
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


_StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_1_2, list("-+0123456789."))


def _expanded_size(node, memo: dict[int, int]) -> int:
    """Number of nodes ``node`` stands for with every alias expanded (memoised by id)."""
    key = id(node)
    if key in memo:
        if memo[key] < 0:
            raise ErtiError("a value contains itself (recursive alias)")
        return memo[key]
    memo[key] = -1  # in progress: meeting it again below is a cycle
    total = 1
    if isinstance(node, yaml.SequenceNode):
        for child in node.value:
            total += _expanded_size(child, memo)
    elif isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            total += _expanded_size(k, memo) + _expanded_size(v, memo)
    memo[key] = total
    return total


def parse_yaml(text: str, source: str) -> Any:
    """The data of a YAML document (safe subset), refusing duplicates and alias bombs.

    Raises
    ------
    ErtiError
        ``"<source>: malformed YAML: <problem> (line L, column C)"``, duplicate keys,
        too many values, or too deeply nested.
    """
    depth = _flow_depth(text)
    if depth > MAX_FLOW_DEPTH:
        raise ErtiError(
            f"{source}: malformed YAML: brackets nested {depth} levels deep "
            f"(at most {MAX_FLOW_DEPTH})"
        )
    loader = _StrictLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        try:
            size = _expanded_size(node, {})
        except ErtiError as exc:
            raise ErtiError(f"{source}: malformed YAML: {exc}") from None
        if size > MAX_DOCUMENT_NODES:
            raise ErtiError(
                f"{source}: YAML document stands for {size:.3g} values with its aliases "
                f"expanded, more than {MAX_DOCUMENT_NODES} (an alias bomb?)"
            )
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or (str(exc).splitlines() or ["error"])[0]
        raise ErtiError(f"{source}: malformed YAML: {problem}{where}") from None
    except RecursionError:
        raise ErtiError(f"{source}: malformed YAML: nested too deeply") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ErtiError(f"{source}: malformed YAML: {str(exc)[:100]}") from None
    finally:
        loader.dispose()


def parse_json(text: str, source: str) -> Any:
    """The data of a JSON document; ``NaN``/``Infinity`` literals are refused.

    Raises
    ------
    ErtiError
        ``"<source>: malformed JSON: <problem> (line L, column C)"`` or too deeply
        nested.
    """

    def constant(name: str):
        raise ValueError(f"{name} is not a JSON number")

    try:
        return json.loads(text, parse_constant=constant)
    except json.JSONDecodeError as exc:
        raise ErtiError(
            f"{source}: malformed JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
        ) from None
    except RecursionError:
        raise ErtiError(f"{source}: malformed JSON: nested too deeply") from None
    except ValueError as exc:
        raise ErtiError(f"{source}: malformed JSON: {str(exc)[:100]}") from None


def parse_toml(text: str, source: str) -> Any:
    """The data of a TOML document.

    Raises
    ------
    ErtiError
        ``"<source>: malformed TOML: <problem>"`` or too deeply nested.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ErtiError(f"{source}: malformed TOML: {exc}") from None
    except RecursionError:
        raise ErtiError(f"{source}: malformed TOML: nested too deeply") from None
    except ValueError as exc:
        raise ErtiError(f"{source}: malformed TOML: {str(exc)[:100]}") from None
