"""A trained model set: the subsets' Fused HMMs with everything needed to use them.

Training writes ``manifest.json`` beside the shards: the shard files and their subsets, the
training settings, the window length, the feature normalisation (norm.json: columns, means,
standard deviations, delta mode, audio sample rate) and the frame rate. The evaluation adds
``synthesis.json``: the synthesis settings and the method the pipeline chose; the hybrid rule
``hybrid.npz`` (the fhmmi-hybrid methods' window regression,
:mod:`avmap.synthesis.hybrid`). Every consumer
(the pipeline's synthesis, ``avmap synthesize`` / ``stream``, the benchmarks) opens a model
set with :func:`open_model_set`, which loads the shards the manifest names and nothing else,
so stale shards of an earlier ``fhmm.shard_size`` are never read.
"""
from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from avmap.frontend import features, whisper, windows
from avmap.model import fhmm, files, mouth_shapes
from avmap.model.bank import ModelBank
from avmap.output import arkit
from avmap.synthesis import hybrid, methods, trajectory
from avmap.synthesis.synthesize import SynthesisConfig

FORMAT = "avmap-model-set"
VERSION = 1
MANIFEST = "manifest.json"
SYNTHESIS = "synthesis.json"
#: Size and SHA-256 of every file of the model set, written once the set is complete.
CHECKSUMS = "checksums.json"


def read_json(path) -> object:
    """A JSON file's content; a one-line error naming the file, line and column if it is not
    valid JSON."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: not found") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text file ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: invalid JSON at line {exc.lineno}, column {exc.colno}: "
                         f"{exc.msg}") from None


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def model_files(directory) -> list[str]:
    """The files of the model set in ``directory``, by name: the manifest, the shards it
    names (.npz and .json), and those of hybrid.npz / .json, expert_*.npz, synthesis.json and
    the exports' mouth_shapes.npz / .json and arkit.json that exist."""
    directory = Path(directory)
    manifest = read_json(directory / MANIFEST)
    names = [MANIFEST] + [f"{s['file']}{ext}" for s in manifest["shards"]
                          for ext in (".npz", ".json")]
    extra = [hybrid.FILE, Path(hybrid.FILE).with_suffix(".json").name, SYNTHESIS,
             mouth_shapes.FILE, mouth_shapes.META, arkit.FILE]
    extra += sorted(p.name for p in directory.glob("expert_*.npz"))
    return names + [n for n in extra if (directory / n).exists()]


def write_checksums(directory) -> Path:
    """Write ``directory``/checksums.json: the size and SHA-256 of every file of the model
    set (:func:`model_files`). The pipeline's evaluate rule writes it last, once the set is
    complete; :func:`open_model_set` verifies it."""
    directory = Path(directory)
    files = {n: {"bytes": (directory / n).stat().st_size, "sha256": _digest(directory / n)}
             for n in model_files(directory)}
    path = directory / CHECKSUMS
    path.write_text(json.dumps({"format": FORMAT, "files": files}, indent=1))
    return path


def verify_checksums(directory) -> None:
    """Refuse a model set whose files differ from checksums.json: a missing, truncated or
    changed file, in one line naming it."""
    directory = Path(directory)
    path = directory / CHECKSUMS
    if not path.exists():
        raise ValueError(f"{path}: missing: the model set cannot be verified (the pipeline's "
                         "evaluate rule writes it: rerun it, or restore the file)")
    sums = read_json(path)
    if not isinstance(sums, dict) or not isinstance(sums.get("files"), dict):
        raise ValueError(f"{path}: not an avmap checksum file")
    for name, want in sums["files"].items():
        f = directory / name
        if Path(name).name != name:
            raise ValueError(f"{path}: {name!r} is not a file of the model set's folder")
        if not f.exists():
            raise ValueError(f"{f}: missing (listed in {CHECKSUMS}): restore it or retrain")
        size = f.stat().st_size
        if size != want.get("bytes"):
            raise ValueError(f"{f}: {size} bytes, {CHECKSUMS} says {want.get('bytes')}: "
                             "truncated or replaced; retrain or restore it")
        digest = _digest(f)
        if digest != want.get("sha256"):
            raise ValueError(f"{f}: contents differ from {CHECKSUMS} (sha256 {digest[:12]}..., "
                             f"expected {str(want.get('sha256'))[:12]}...): retrain or restore it")


def write_manifest(directory, shards: dict[str, list[int]], training: dict, window: int,
                   norm: dict) -> Path:
    """Write ``directory``/manifest.json. shards: {file stem: [subset ids]} (e.g. "shard0");
    training: the ``fhmm`` settings; norm: the front end's normalisation (norm.json)."""
    path = Path(directory) / MANIFEST
    path.write_text(json.dumps({
        "format": FORMAT, "version": VERSION,
        "shards": [{"file": f, "subsets": sorted(map(int, s))} for f, s in shards.items()],
        "training": training, "window": int(window), "frame_rate_hz": 1.0 / features.STEP_S,
        "deltas": norm.get("deltas", "centred"), "audio_rate": norm.get("audio_rate"),
        "norm": norm}, indent=1))
    return path


def write_synthesis(directory, synthesis: dict, default_method: str,
                    stream_method: str, voice: dict | None = None) -> Path:
    """Write ``directory``/synthesis.json: the synthesis settings, the chosen method, the
    chosen streamable one (``avmap stream``'s default) and the training voices' range
    (:func:`avmap.synthesis.guard.voice_range`)."""
    path = Path(directory) / SYNTHESIS
    path.write_text(json.dumps({"synthesis": synthesis, "default_method": default_method,
                                "stream_method": stream_method, "voice": voice}, indent=1))
    return path


@dataclass
class ModelSet:
    """An opened model set: the bank, the normalisation and the settings it was made with."""

    directory: Path
    models: dict[int, fhmm.FusedHMM]
    manifest: dict
    synthesis: SynthesisConfig = field(default_factory=SynthesisConfig)
    default_method: str = methods.PAPER
    stream_method: str = "fhmmi-causal"
    voice: dict | None = None      # the training voices' range (synthesis.guard)

    @property
    def norm(self) -> dict:
        """The front end's normalisation statistics (norm.json)."""
        return self.manifest["norm"]

    @property
    def standardiser(self) -> windows.Standardiser:
        return windows.Standardiser.from_norm(self.norm)

    @property
    def window(self) -> int:
        return int(self.manifest["window"])

    @property
    def deltas(self) -> str:
        return self.manifest["deltas"]

    @property
    def audio(self) -> str:
        """The audio front end it hears with (``frontend.audio``; "mfcc")."""
        return self.norm.get("audio", "mfcc")

    @property
    def phone_features(self) -> str:
        """The phone features beside its MFCCs (``frontend.phone_features``; "none")."""
        return self.norm.get("phone_features", "none")

    def dynamics(self):
        """Precisions (2, Dv) of the visual deltas for the trajectory methods, None when the
        model set predates them (:func:`avmap.synthesis.trajectory.dynamics`)."""
        if "visual_dynamics" not in self.norm:
            return None
        return trajectory.dynamics(self.norm, self.standardiser.visual_columns)

    def hybrid(self):
        """The fhmmi-hybrid methods' window regression and calibration
        (:class:`avmap.synthesis.hybrid.Hybrid`), None when the model set has none (hybrid.npz)."""
        path = self.directory / hybrid.FILE
        if not path.exists():
            return None
        st = self.standardiser
        return hybrid.Hybrid.load(path, self.window, len(st.audio_columns),
                                  len(st.visual_columns))

    @functools.cached_property
    def mouth_shapes(self):
        """The Rhubarb shape classifier (:mod:`avmap.model.mouth_shapes`), None without one."""
        return mouth_shapes.load(self.directory)

    @functools.cached_property
    def arkit(self) -> dict | None:
        """The pooled ARKit calibration (:mod:`avmap.output.arkit`), None without arkit.json."""
        return arkit.load(self.directory)

    @functools.cached_property
    def bank(self) -> ModelBank:
        """All subsets as one bank for synthesis, built once per opened model set."""
        return ModelBank.from_models(self.models)


def open_model_set(directory, verify: bool = True) -> ModelSet:
    """Open the model set in ``directory`` (a pipeline's results/models) through its
    manifest; the synthesis settings and chosen method come from synthesis.json when the
    evaluation has written it (else the defaults, the paper's fhmmi-middle and, to stream,
    fhmmi-causal). With ``verify`` (users' commands), every file must match checksums.json
    first; the pipeline's own rules, which run before the set is complete, open it with
    ``verify=False``."""
    directory = Path(directory)
    path = directory / MANIFEST
    if verify and (path.exists() or (directory / CHECKSUMS).exists()):
        verify_checksums(directory)
    if not path.exists():
        raise FileNotFoundError(f"{directory}: no {MANIFEST}: not a model set (the pipeline's "
                                "training_summary writes it; rerun it for an older results "
                                "folder)")
    manifest = read_json(path)
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise ValueError(f"{path}: not an avmap model-set manifest")
    models = {}
    norm = manifest.get("norm", {})
    files.check_norm(path, norm)
    if "encoder" in norm:
        whisper.check_basis(norm["encoder"], str(path),
                            norm["encoder"].get("chunking", "centred")
                            if isinstance(norm["encoder"], dict) else "centred")
    columns = norm.get("columns", [])
    dv = sum(c.startswith("fap") for c in columns)
    for shard in manifest["shards"]:
        loaded = fhmm.load(directory / shard["file"])
        if sorted(loaded) != shard["subsets"]:
            raise ValueError(f"{directory / shard['file']}: holds subsets {sorted(loaded)}, "
                             f"the manifest says {shard['subsets']}")
        for sid, m in loaded.items():
            widths = (m.audio_hmm_.means_.shape[-1], m.visual_hmm_.means_.shape[-1])
            if widths != (len(columns) - dv, dv):
                raise fhmm.ModelError(
                    f"{directory / shard['file']}.npz: subset {sid}: {widths[0]} audio and "
                    f"{widths[1]} visual features, the model set's normalisation has "
                    f"{len(columns) - dv} and {dv}")
        models.update(loaded)
    out = ModelSet(directory, models, manifest)
    synth = directory / SYNTHESIS
    if synth.exists():
        s = read_json(synth)
        try:
            out.synthesis = SynthesisConfig.from_dict(s["synthesis"])
            out.default_method = methods.get(s["default_method"]).name
            out.stream_method = methods.get(s.get("stream_method", out.stream_method)).name
            out.voice = s.get("voice")
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{synth}: {exc}") from None
    return out
