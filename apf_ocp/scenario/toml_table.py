"""One TOML table with its dotted location, for the scenario and study readers:
unknown keys are reported with a "did you mean" hint, and every error names the key."""
from __future__ import annotations

import dataclasses
import difflib

from ..errors import ScenarioError


class Table:
    """One TOML table with its dotted location; keys not in ``allowed`` are
    reported as unknown with a "did you mean" hint."""

    def __init__(self, data, prefix: str, allowed: tuple):
        if not isinstance(data, dict):
            raise ScenarioError(f"expected a table, got {type(data).__name__}", prefix or None)
        self.data, self.prefix, self.allowed = data, prefix, allowed
        unknown = [k for k in data if k not in allowed]
        if unknown:
            key = unknown[0]
            hint = difflib.get_close_matches(key, allowed, n=1)
            extra = f"; did you mean {hint[0]!r}?" if hint else f"; known keys: {', '.join(allowed)}"
            if not key.isprintable() or not key.strip() or key != key.strip():  # a key with newlines or escapes:
                raise ScenarioError(f"unknown key {key!r}{extra}", self.prefix or None)  # quoted, not printed raw
            raise ScenarioError(f"unknown key{extra}", self.key(key))

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def has(self, name: str) -> bool:
        return name in self.data

    def get(self, name, default=None, required=False):
        if name not in self.data:
            if required:
                raise ScenarioError("is required", self.key(name))
            return default
        return self.data[name]

    def table(self, name, allowed):
        return Table(self.data.get(name, {}), self.key(name), allowed)


def union(*key_lists) -> tuple:
    """The keys of several tuples, each once, in order of first appearance."""
    return tuple(dict.fromkeys(k for keys in key_lists for k in keys))


def required(field: dataclasses.Field) -> bool:
    return field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING
