"""Bounded reading of YAML and JSON files given by the user (recipes, search spaces, grid files).

A file is a regular file of at most ``max_bytes`` (:func:`agents.runs.files.read_bytes`), parsed
with PyYAML's safe loader (no ``!!python/...`` tags) or :mod:`json`; a YAML file holds at most
:data:`MAX_ALIASES` aliases and its value, aliases expanded, at most :data:`MAX_NODES` nodes
(ten lines of nested aliases expand to hundreds of millions of nodes), and neither format may
nest deeper than Python's recursion allows.  Every failure is one :class:`RunFileError` line
naming the file.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from agents.runs.files import RunFileError, read_bytes
from torsioride_env.checks import short_text

MAX_ALIASES = 1000  #: aliases (``*name``) a YAML file may hold
MAX_NODES = 100_000  #: scalars, lists and mappings of the parsed value, aliases expanded


class _BoundedLoader(yaml.SafeLoader):
    """The safe loader, counting the aliases it resolves."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self.n_aliases = getattr(self, "n_aliases", 0) + 1
            if self.n_aliases > MAX_ALIASES:
                raise yaml.YAMLError(f"more than {MAX_ALIASES} aliases")
        return super().compose_node(parent, index)


def expanded_size(value, limit: int = MAX_NODES) -> int:
    """Nodes of ``value`` with shared parts counted every time they occur (stops past ``limit``)."""
    n, stack = 0, [value]
    while stack and n <= limit:
        v = stack.pop()
        n += 1
        if isinstance(v, dict):
            stack.extend(v.keys())
            stack.extend(v.values())
        elif isinstance(v, (list, tuple)):
            stack.extend(v)
    return n


def _describe(e: Exception) -> str:
    """One line of a parse error: PyYAML's problem and its line, or the first line of the message."""
    if isinstance(e, yaml.MarkedYAMLError) and e.problem:
        mark = e.problem_mark
        return short_text(f"{e.problem}{f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''}")
    return short_text(e)


def load_yaml(path, max_bytes: int, what: str = "file", json_too: bool = False):
    """The parsed value of a YAML file (or, ``json_too`` and a ``.json`` suffix, of a JSON file)."""
    path = Path(path)
    data = read_bytes(path, max_bytes, what)
    try:
        if json_too and path.suffix.lower() == ".json":
            value = json.loads(data.decode("utf-8"))
        else:
            loader = _BoundedLoader(data.decode("utf-8"))
            try:
                value = loader.get_single_data()
            finally:
                loader.dispose()
    except RecursionError:
        raise RunFileError(f"cannot read {what} {path}: nested too deeply") from None
    except (yaml.YAMLError, ValueError) as e:  # (json.JSONDecodeError and UnicodeDecodeError are ValueErrors)
        raise RunFileError(f"cannot parse {what} {path}: {_describe(e)}") from None
    if expanded_size(value) > MAX_NODES:
        raise RunFileError(f"{what} {path} expands to more than {MAX_NODES} values (aliases expanded); refused")
    return value
