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


def config_errors(config: dict, schema: dict) -> list[str]:
    """Every violation of the JSON ``schema`` by ``config``, one line each, naming the key.

    E.g. "frontend.lowpass_hz: 'fast' is not of type 'number'" or "clustering: unknown key
    'n_pass11'". Empty when the config is valid.
    """
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema)
    out = []
    for err in sorted(validator.iter_errors(config), key=lambda e: list(map(str, e.path))):
        where = ".".join(str(p) for p in err.absolute_path) or "config"
        if err.validator == "additionalProperties":
            known = sorted(err.schema.get("properties", {}))
            extra = sorted(set(err.instance) - set(known))
            out.append(f"{where}: unknown key {', '.join(map(repr, extra))} (known: "
                       f"{', '.join(known)})")
        else:
            out.append(f"{where}: {err.message}")
    return out
