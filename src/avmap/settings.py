"""Settings dataclasses built from config sections (plain dicts from YAML)."""
from __future__ import annotations

import dataclasses


def from_mapping(cls, section: dict | None, name: str):
    """An instance of the dataclass ``cls`` from a config ``section``.

    Lists become tuples where the field's default is a tuple; an unknown key is an error
    naming the section ``name`` and the key.
    """
    d = dict(section or {})
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise ValueError(f"unknown {name} settings: {unknown}; known: {sorted(fields)}")
    for key, value in d.items():
        if isinstance(fields[key].default, tuple) and value is not None:
            d[key] = tuple(value)
    return cls(**d)
