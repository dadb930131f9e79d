"""YAML as people write numbers: the YAML 1.2 core schema on top of PyYAML's safe loader.

PyYAML implements YAML 1.1, whose resolver reads ``3e-4`` and ``1e6`` as *strings* (1.1 floats
need a dot and a signed exponent), ``010`` as octal 8, ``1:30`` as the base-60 integer 90,
``2024-01-01`` as a date and ``yes``/``no``/``on``/``off`` as booleans. Every YAML file and
``--set`` value cptmarl reads goes through ``Yaml12Loader`` instead, which resolves plain
scalars by the YAML 1.2 core schema (https://yaml.org/spec/1.2.2/#1032-tag-resolution):

* null: ``null Null NULL ~`` and the empty value;
* bool: ``true True TRUE false False FALSE`` only. ``yes/no/on/off/y/n`` stay strings, as
  YAML 1.2 says; every boolean setting rejects them with a one-line error, so a 1.1-style file
  fails loudly rather than being read differently;
* int: ``[-+]?[0-9]+`` (decimal, leading zeros allowed), ``0o[0-7]+``, ``0x[0-9a-fA-F]+``;
* float: ``[-+]?(\\.[0-9]+|[0-9]+(\\.[0-9]*)?)([eE][-+]?[0-9]+)?`` (so ``3e-4``, ``1e6``,
  ``-2.5E+3``, ``.5``, ``1.``), ``[-+]?.inf`` and ``.nan`` (any of their three spellings);
* anything else is a string (no timestamps, no base 60, no ``_`` digit separators).

Explicit tags keep working (``!!str 1``, ``!!float 1``). ``Yaml12Dumper`` quotes strings
that a 1.2 or a 1.1 reader would read as something else, so written configs read back unchanged.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import yaml

_NULL = re.compile(r"^(?:~|null|Null|NULL|)$")
_BOOL = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_INT = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_FLOAT = re.compile(
    r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
)
_TAG = "tag:yaml.org,2002:"


def _core_schema_resolvers() -> dict[Any, list]:
    """The implicit resolvers of PyYAML's SafeLoader, with bool/int/float/timestamp replaced."""
    replaced = {_TAG + t for t in ("bool", "int", "float", "null", "timestamp", "value")}
    table: dict[Any, list] = {}
    for first, entries in yaml.SafeLoader.yaml_implicit_resolvers.items():
        kept = [(tag, rx) for tag, rx in entries if tag not in replaced]
        if kept:
            table[first] = kept
    additions = (
        (_TAG + "null", _NULL, ["~", "n", "N", ""]),
        (_TAG + "bool", _BOOL, list("tTfF")),
        (_TAG + "int", _INT, list("-+0123456789")),
        (_TAG + "float", _FLOAT, list("-+0123456789.")),
    )
    for tag, rx, firsts in additions:
        for ch in firsts:
            table.setdefault(ch, []).append((tag, rx))
    return table


def _construct_int(loader: yaml.SafeLoader, node: yaml.Node) -> int:
    text = str(loader.construct_scalar(node)).strip()
    try:
        if text.startswith("0o"):
            return int(text[2:], 8)
        if text.startswith("0x"):
            return int(text[2:], 16)
        return int(text, 10)
    except ValueError:
        raise yaml.constructor.ConstructorError(
            None, None, f"{text!r} is not an integer", node.start_mark
        ) from None


def _construct_float(loader: yaml.SafeLoader, node: yaml.Node) -> float:
    text = str(loader.construct_scalar(node)).strip()
    lowered = text.lower()
    if lowered in (".nan", "+.nan", "-.nan"):
        return math.nan
    if lowered in (".inf", "+.inf"):
        return math.inf
    if lowered == "-.inf":
        return -math.inf
    try:
        return float(text)
    except ValueError:
        raise yaml.constructor.ConstructorError(
            None, None, f"{text!r} is not a number", node.start_mark
        ) from None


def _construct_bool(loader: yaml.SafeLoader, node: yaml.Node) -> bool:
    text = str(loader.construct_scalar(node)).strip().lower()
    if text not in ("true", "false"):
        raise yaml.constructor.ConstructorError(
            None, None, f"{text!r} is not true or false", node.start_mark
        )
    return text == "true"


class Yaml12Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` resolving plain scalars by the YAML 1.2 core schema."""

    yaml_implicit_resolvers = _core_schema_resolvers()


Yaml12Loader.add_constructor(_TAG + "int", _construct_int)
Yaml12Loader.add_constructor(_TAG + "float", _construct_float)
Yaml12Loader.add_constructor(_TAG + "bool", _construct_bool)


def _union(a: dict[Any, list], b: dict[Any, list]) -> dict[Any, list]:
    out = {k: list(v) for k, v in a.items()}
    for k, entries in b.items():
        out.setdefault(k, []).extend(entries)
    return out


class Yaml12Dumper(yaml.SafeDumper):
    """``yaml.SafeDumper`` that quotes every string that a YAML 1.2 *or* 1.1 reader would take
    for something else (``'3e-4'``, ``'yes'``), so written files read back the same anywhere."""

    yaml_implicit_resolvers = _union(
        yaml.SafeDumper.yaml_implicit_resolvers, _core_schema_resolvers()
    )


#: What can go wrong inside a YAML load besides ``yaml.YAMLError`` (explicit tags such as
#: ``!!binary`` or ``!!timestamp`` with a bad value raise these from PyYAML's constructors).
LOAD_ERRORS = (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError)


def loads(text: str) -> Any:
    """Parse one YAML document with the 1.2 core schema (raises the errors in LOAD_ERRORS)."""
    return yaml.load(text, Loader=Yaml12Loader)  # noqa: S506 (a SafeLoader subclass)


def load_path(path: str | Path) -> Any:
    return loads(Path(path).read_text(encoding="utf-8"))


def dumps(data: Any, **kwargs: Any) -> str:
    """YAML text that ``loads`` reads back as ``data`` (``sort_keys=False`` by default)."""
    kwargs.setdefault("sort_keys", False)
    return yaml.dump(data, Dumper=Yaml12Dumper, **kwargs)


def first_line(exc: BaseException) -> str:
    """The first non-empty line of an error message (PyYAML's span several lines)."""
    for line in str(exc).splitlines():
        if line.strip():
            return line.strip()
    return type(exc).__name__
