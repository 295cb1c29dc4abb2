"""Settings dataclasses built from config sections (plain dicts from YAML)."""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import yaml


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


def read_yaml(path) -> dict:
    """A YAML config file as a dict; a one-line error naming the file if it is not one."""
    try:
        with open(path) as h:
            out = yaml.safe_load(h)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({exc.__class__.__name__}: "
                         f"{str(exc).splitlines()[0]})") from None
    if not isinstance(out, dict):
        raise ValueError(f"{path}: not a YAML mapping of config sections")
    return out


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
    return out + value_errors(config)


#: Training jobs a config may ask for (classes / fhmm.shard_size): beyond, the workflow's DAG
#: alone takes minutes to build (100 000 classes: 25 002 jobs, still building after 9 min).
MAX_TRAINING_JOBS = 1000


def value_errors(config: dict) -> list[str]:
    """The pipeline's rules that a JSON schema cannot say, one line each, naming the key: a
    results folder that is not empty, an odd window, EM weights that are finite with a
    positive sum (only k1 : k2 matters)."""
    out = []
    results = config.get("results")
    if isinstance(results, str) and (not results.strip()
                                     or Path(results.strip()).resolve() == Path("/")):
        out.append(f"results: {results!r} names no folder (every output would go to the "
                   "filesystem root); give a folder, e.g. results")
    window = config.get("clustering", {}).get("window")
    if isinstance(window, float):
        out.append(f"clustering.window: {window} is not a whole number of frames written as "
                   f"one; write {window:.0f}" if window.is_integer() else
                   f"clustering.window: {window} is not a whole number of frames")
    elif isinstance(window, int) and window % 2 == 0:
        out.append(f"clustering.window: {window} is even; a window is 6 frames back, the "
                   "current one and 6 ahead, so its length must be odd (e.g. 13)")
    clus, fh = config.get("clustering", {}), config.get("fhmm", {})
    n1, n2, size = clus.get("n_pass1", 40), clus.get("n_pass2", 40), fh.get("shard_size", 10)
    if all(isinstance(v, int) and v > 0 for v in (n1, n2, size)):
        jobs = -(-(n1 + n2) // size)
        if jobs > MAX_TRAINING_JOBS:
            out.append(f"clustering.n_pass1 + n_pass2 = {n1 + n2} visual classes make {jobs} "
                       f"training jobs of fhmm.shard_size {size}, more than "
                       f"{MAX_TRAINING_JOBS}: fewer classes or a larger shard_size")
    synth = config.get("synthesis", {})
    k1, k2 = synth.get("k1", 0.8), synth.get("k2", 0.2)
    if all(isinstance(k, (int, float)) for k in (k1, k2)):
        out += em_weight_errors(k1, k2, "synthesis.")
    return out


def em_weight_errors(k1: float, k2: float, prefix: str = "") -> list[str]:
    """What is wrong with the EM weights k1, k2 (the pipeline's ``synthesis`` and the
    command line's ``--k1`` / ``--k2`` alike): each finite and >= 0, their sum positive (only
    k1 : k2 matters)."""
    if not (math.isfinite(k1) and math.isfinite(k2)):
        return [f"{prefix}k1 / k2: {k1} / {k2} must be finite numbers"]
    if min(k1, k2) < 0:
        return [f"{prefix}k1 / k2: {k1} / {k2} must be >= 0"]
    if k1 + k2 <= 0:
        return [f"{prefix}k1 + k2 is {k1 + k2}: the EM weighs the coupling and the visual HMM "
                "by k1 : k2, so at least one must be positive"]
    return []


def config_reference(schema: dict) -> str:
    """The configuration reference (Markdown) of the JSON ``schema`` of config.yaml: one
    table per section, a row per key with its type, default, allowed values and meaning."""
    out = ["# Configuration reference", "",
           "Every key of `config.yaml`, generated from `workflow/schemas/config.schema.yaml` "
           "(`python -m avmap.settings > docs/configuration.md`; a test keeps the two in "
           "sync). The Snakefile validates a config against the schema, one line per problem "
           "naming the key, and fills in the defaults of the keys it leaves out.", ""]

    def cell(text) -> str:
        return " ".join(str(text).split()).replace("|", "\\|")

    def allowed(node: dict) -> str:
        if "enum" in node:
            return ", ".join(f"`{v}`" for v in node["enum"])
        bounds = [(k, s) for k, s in (("minimum", ">="), ("exclusiveMinimum", ">"),
                                      ("maximum", "<="), ("exclusiveMaximum", "<"))
                  if k in node]
        return ", ".join(f"{s} {node[k]}" for k, s in bounds)

    def kind(node: dict) -> str:
        t = node.get("type", "")
        return " or ".join(t) if isinstance(t, list) else t

    def section(node: dict, path: tuple) -> None:
        leaves = [(k, v) for k, v in node.get("properties", {}).items()
                  if v.get("type") != "object"]
        if leaves:
            title = ".".join(path) if path else "top level"
            out.extend([f"## `{title}`" if path else "## Top level", ""])
            if path:
                out.extend([cell(node.get("description", "")), ""])
            out.extend(["| key | type | default | allowed | meaning |", "|---|---|---|---|---|"])
            for key, sub in leaves:
                default = f"`{json.dumps(sub['default'])}`" if "default" in sub else ""
                if sub.get("items", {}).get("type") == "object":
                    default = "see below"
                out.append(f"| `{key}` | {kind(sub)} | {default} | {allowed(sub)} | "
                           f"{cell(sub.get('description', ''))} |")
            out.append("")
        for key, sub in node.get("properties", {}).items():
            if sub.get("type") == "object":
                section(sub, path + (key,))
            elif sub.get("items", {}).get("type") == "object":
                out.extend([f"The default `{'.'.join(path + (key,))}`:", "", "```yaml",
                            yaml.safe_dump(sub.get("default"), sort_keys=False).strip(),
                            "```", ""])
                section(sub["items"], path + (f"{key}[]",))

    section(schema, ())
    return "\n".join(out)


if __name__ == "__main__":
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    print(config_reference(yaml.safe_load(
        (repo / "workflow" / "schemas" / "config.schema.yaml").read_text())), end="")
