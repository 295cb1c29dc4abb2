"""What the numbers of a model set's files must be: each array and value checked on load,
the file and the field named when one is not (a training bug or a hand edit that the
checksums cannot see, since they are rewritten with the file)."""
from __future__ import annotations

import math

import numpy as np


def check_arrays(path, arrays: dict, shapes: dict) -> None:
    """ValueError naming ``path`` unless each of ``shapes`` {key: shape} is in ``arrays``
    with that shape, holding finite floats."""
    for key, shape in shapes.items():
        if key not in arrays or arrays[key].shape != shape:
            raise ValueError(f"{path}: {key} has shape "
                             f"{arrays[key].shape if key in arrays else 'missing'}, the model "
                             f"set needs {shape}")
        if not np.issubdtype(arrays[key].dtype, np.floating):
            raise ValueError(f"{path}: {key} holds {arrays[key].dtype} values, not floats")
        if not np.isfinite(arrays[key]).all():
            raise ValueError(f"{path}: {key} holds NaN or infinite values")


def check_values(path, label: str, values: dict, names=None, positive: bool = False) -> None:
    """ValueError naming ``path``, ``label`` and the key unless ``values`` {key: number} holds
    each of ``names`` (default: its keys) as a finite number (with ``positive``, > 0)."""
    for key in values if names is None else names:
        if key not in values:
            raise ValueError(f"{path}: {label} lacks {key}")
        v = values[key]
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if not ok or (positive and v <= 0):
            raise ValueError(f"{path}: {label} {key} is {v!r}, not a "
                             f"{'positive' if positive else 'finite'} number")


def check_norm(path, norm: dict) -> None:
    """The normalisation of a model set (its manifest's "norm"): as many means and stds as
    columns, every mean finite, every std positive (the features are divided by it)."""
    try:
        columns, mean, std = list(norm["columns"]), list(norm["mean"]), list(norm["std"])
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: norm lacks columns, mean or std ({exc})") from None
    for name, values in (("mean", mean), ("std", std)):
        if len(values) != len(columns):
            raise ValueError(f"{path}: norm has {len(columns)} columns but {len(values)} {name}")
    check_values(path, "norm mean of", dict(zip(columns, mean)))
    check_values(path, "norm std of", dict(zip(columns, std)), positive=True)
