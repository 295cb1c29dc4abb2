"""The method registry: one record per synthesis method, and the sets the pipeline computes.

A method is a window source (where each frame's 13-frame window of visual features and its
precisions come from) and an assembly (how frames are made from the windows covering them).
Synthesis, streaming, evaluation, the report and the command line ask a method's
:class:`Method` record for what it is; nothing reads its name's spelling.

Method names are stable (``metrics.csv`` stays comparable across runs); ``fhmmi-middle`` is
the paper's method.
"""
from __future__ import annotations

from dataclasses import dataclass

#: Window sources, and what each is.
SOURCES = {
    "hard": "FHMM inversion of each window's best subset",
    "smoothed": "FHMM inversion, subsets chosen by a Viterbi over the utterance with the "
                "training transition counts",
    "coupling": "FHMM inversion with k1 = 1, k2 = 0 (the coupling term only)",
    "coupling-means": "no inversion: the chosen subset's coupling means along the audio "
                      "state path",
    "soft": "FHMM inversion of each window's n_best best subsets, mixed by posterior",
    "hybrid": "the soft FHMM windows fused by precision with a window regression's",
    "expert": "the hybrid's window regression alone (no FHMM)",
    "ridge": "ridge regression from the 13-frame audio window",
    "mlp": "feed-forward network (one ReLU layer) from the audio window's whitened PCA",
    "gmm": "joint-density GMM regression (MMSE) from the audio window's PCA",
    "gmm-mlpg": "GMM mapping with dynamic features: conditional Gaussians of [frame, delta, "
                "delta-delta]",
}

#: Assemblies, what each is, and the frames after t that frame t waits for (a function of
#: the half window h; None: the end of the utterance).
ASSEMBLIES = {
    "middle": ("the middle frame of the window centred on the frame", lambda h: h),
    "causal": ("the mean of the windows covering the frame that are complete at t + h",
               lambda h: h),
    "overlap-add": ("the mean of all windows covering the frame", lambda h: 2 * h),
    "trajectory": ("the windows' Gaussians combined by precision, a smooth trajectory by "
                   "MLPG over the utterance", lambda h: None),
    "trajectory-lag": ("an MLPG trajectory with a fixed lag: only windows complete by t + h",
                       lambda h: h),
}

#: Sources computed by the baselines rule (fitted regressors); the others by the synthesize
#: rule from the model set.
BASELINE_SOURCES = ("ridge", "mlp", "gmm", "gmm-mlpg")

#: Sources whose windows need the hybrid's window regression.
REGRESSION_SOURCES = ("hybrid", "expert")


def delay_ms(lookahead_frames: int | None, deltas: str = "centred", audio: str = "mfcc") -> float:
    """Algorithmic delay (ms) of a method whose output at frame t needs features up to t + L.

    From frame t's time stamp to the last audio sample it depends on: L frames and the audio
    after a frame's time stamp that the front end ``audio`` needs for it
    (:func:`avmap.frontend.features.lookahead_s`: with the MFCCs, 4 frames with centred
    deltas, none with causal ones, and the half analysis window, 12.5 ms).
    """
    from avmap.frontend import features      # the registry itself imports no numerical stack
    if lookahead_frames is None:
        return float("inf")
    return lookahead_frames * features.STEP_S * 1000 + features.lookahead_s(audio, deltas) * 1000


@dataclass(frozen=True)
class Method:
    """One synthesis method.

    name : its name in ``metrics.csv`` and on the command line.
    source : a key of :data:`SOURCES`.
    assembly : a key of :data:`ASSEMBLIES`.
    family : "FHMM", "regression" or "GMM" (the report's colours and budget tables).
    core : computed by default (``synthesis.methods: core``); else only with ``all``.
    candidate : ``synthesis.assembly: auto`` may pick it as the model set's default.
    """

    name: str
    source: str
    assembly: str
    family: str
    core: bool = False
    candidate: bool = False

    def lookahead(self, half: int) -> int | None:
        """Frames after t that frame t needs (None: the whole utterance)."""
        if self.source == "smoothed":
            return None
        return ASSEMBLIES[self.assembly][1](half)

    def delay_ms(self, half: int, deltas: str = "centred", audio: str = "mfcc") -> float:
        """Algorithmic delay (ms) with half window ``half`` and the front end ``audio``
        (:func:`delay_ms` of :meth:`lookahead`)."""
        return delay_ms(self.lookahead(half), deltas, audio)

    @property
    def streamable(self) -> bool:
        """Whether :class:`avmap.synthesis.stream.StreamingSynthesizer` runs it frame by frame."""
        return self.source in ("hard", "soft", "hybrid") and \
            self.assembly in ("middle", "causal", "overlap-add", "trajectory-lag")

    @property
    def blockwise(self) -> bool:
        """Whether :func:`avmap.synthesis.synthesize.synthesize_method` runs it block by block
        on audio
        of any length (all synthesis-rule methods but the utterance-wide subset Viterbi)."""
        return self.source not in BASELINE_SOURCES and self.source != "smoothed"

    @property
    def baseline(self) -> bool:
        """A regression or GMM a user would try instead (the bootstrap's reference pool)."""
        return self.source in BASELINE_SOURCES or self.source == "expert"

    @property
    def needs_regression(self) -> bool:
        """Whether it needs the hybrid's window regression (``models/hybrid.npz``)."""
        return self.source in REGRESSION_SOURCES

    @property
    def trajectory(self) -> bool:
        """Whether its assembly is an MLPG trajectory (needs the visual dynamics)."""
        return self.assembly.startswith("trajectory")

    @property
    def description(self) -> str:
        """One line: the source, then the assembly."""
        paper = " (the paper)" if self.name == PAPER else ""
        return f"{SOURCES[self.source]}; {ASSEMBLIES[self.assembly][0]}{paper}"


#: The paper's method.
PAPER = "fhmmi-middle"

#: Names of the methods in the core set: the paper's, the FHMM methods no other beats on
#: every split at equal or lower delay, each one's expert twin at the same delay, and the
#: strongest baselines (docs/methods.md says why each is in).
CORE = ("fhmmi-middle", "fhmmi-hybrid-overlap-add", "fhmmi-hybrid-trajectory-lag",
        "fhmmi-hybrid-trajectory", "expert-overlap-add", "expert-trajectory-lag",
        "expert-trajectory", "expert-causal", "ridge", "mlp", "gmm-mlpg")


def _registry() -> dict[str, Method]:
    rows = [("fhmmi-middle", "hard", "middle"), ("fhmmi-overlap-add", "hard", "overlap-add"),
            ("fhmmi-causal", "hard", "causal"), ("fhmmi-smoothed", "smoothed", "middle"),
            ("fhmmi-coupling-only", "coupling", "middle"),
            ("coupling-means", "coupling-means", "middle"),
            ("fhmmi-trajectory", "hard", "trajectory"),
            ("fhmmi-trajectory-lag", "hard", "trajectory-lag")]
    for src, assemblies in (("soft", ("middle", "causal", "overlap-add", "trajectory",
                                      "trajectory-lag")),
                            ("hybrid", ("middle", "causal", "overlap-add", "trajectory",
                                        "trajectory-lag")),
                            ("expert", ("causal", "overlap-add", "trajectory",
                                        "trajectory-lag"))):
        prefix = "expert" if src == "expert" else f"fhmmi-{src}"
        rows += [(f"{prefix}-{a}", src, a) for a in assemblies]
    rows += [("ridge", "ridge", "middle"), ("mlp", "mlp", "middle"), ("gmm", "gmm", "middle"),
             ("gmm-mlpg", "gmm-mlpg", "trajectory")]
    family = lambda src: ("GMM" if src.startswith("gmm") else
                          "regression" if src in ("ridge", "mlp", "expert") else "FHMM")
    return {name: Method(name, src, a, family(src), core=name in CORE,
                         candidate=family(src) == "FHMM" and src not in ("coupling",
                                                                         "coupling-means"))
            for name, src, a in rows}


#: Every method, by name, in the order the report lists them.
REGISTRY: dict[str, Method] = _registry()
#: The methods that stream (their records' ``streamable``).
STREAMABLE = tuple(m.name for m in REGISTRY.values() if m.streamable)

#: The values of ``synthesis.methods``.
METHOD_SETS = ("core", "all")


def get(name: str) -> Method:
    """The record of a method; a clear error for an unknown name."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; one of {', '.join(REGISTRY)}") from None


def selected(which: str = "core") -> tuple[Method, ...]:
    """The methods of a set: ``core`` or ``all``."""
    if which not in METHOD_SETS:
        raise ValueError(f"synthesis.methods {which!r} is not one of {METHOD_SETS}")
    return tuple(m for m in REGISTRY.values() if which == "all" or m.core)


def names(methods) -> tuple[str, ...]:
    """The names of some records."""
    return tuple(m.name for m in methods)
