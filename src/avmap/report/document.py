"""Figures and the self-contained HTML report of a pipeline run."""
from __future__ import annotations

import base64
import io
import json
from dataclasses import dataclass, field

import jinja2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.evaluation import scoring  # noqa: E402
from avmap.frontend import features  # noqa: E402
from avmap.model import training  # noqa: E402
from avmap.output import player  # noqa: E402
from avmap.report import adaptation as adaptation_curve  # noqa: E402
from avmap.synthesis import methods as registry  # noqa: E402


#: Colour map of each method family: FHMM variants blue, regressions orange, GMMs green.
FAMILY_CMAPS = {"FHMM": "Blues", "regression": "Oranges", "GMM": "Greens"}


def method_colours(names) -> dict[str, str]:
    """A colour (hex) per method: its family's hue (:data:`FAMILY_CMAPS`), a different shade
    per method of the family, the same for every figure and the player."""
    out = {}
    names = sorted(set(names))
    for fam, cmap in FAMILY_CMAPS.items():
        members = [m for m in names if registry.get(m).family == fam]
        shades = np.linspace(0.95, 0.45, len(members)) if len(members) > 1 else [0.75]
        for m, v in zip(members, shades):
            out[m] = matplotlib.colors.to_hex(plt.get_cmap(cmap)(v))
    return out


def traces_figure(truth: pd.DataFrame, preds: pd.DataFrame, utterances: dict[str, str],
                  methods: list[str], faps=("fap51", "fap52")):
    """The paper's Fig. 1: FAP traces, synthesis against ground truth.

    utterances: {label: utterance id}, one column of panels each; one row per FAP.
    """
    fig, axes = plt.subplots(len(faps), len(utterances), figsize=(6 * len(utterances), 5),
                             squeeze=False, sharex="col")
    colours = method_colours(preds["method"].unique())
    for j, (label, utt) in enumerate(utterances.items()):
        t = truth[truth["utterance"] == utt].sort_values("frame")
        u = preds[preds["utterance"] == utt]
        synth = {m: u[u["method"] == m].sort_values("frame") for m in methods}
        for i, f in enumerate(faps):
            ax = axes[i, j]
            ax.plot(t["time"], t[f].where(t["valid"]), color="black", lw=2, label="ground truth")
            for m, p in synth.items():
                ax.plot(features.frame_times(len(p)), p[f], lw=1.3, label=m, color=colours[m])
            ax.set_ylabel(f"{f.upper()} (FAPU)")
            if i == 0:
                ax.set_title(f"{label}: {utt}")
        axes[-1, j].set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig


def bars_figure(metrics: pd.DataFrame, methods: list[str]):
    """The paper's Fig. 2: ACC and normalised MSE per FAP, for validation, test and new
    speakers (the splits the metrics have)."""
    splits = [s for s in corpus.EVALUATED_SPLITS if s in set(metrics["split"])]
    fig, axes = plt.subplots(2, len(splits), figsize=(7 * len(splits), 6), squeeze=False)
    faps = [f for f in metrics["fap"].unique() if f != "mean"] + ["mean"]
    width = 0.8 / len(methods)
    colours = method_colours(methods)
    for j, split in enumerate(splits):
        for i, col in enumerate(("acc", "mse")):
            ax = axes[i, j]
            for k, m in enumerate(methods):
                sel = metrics[(metrics["split"] == split) & (metrics["method"] == m)]
                vals = sel.set_index("fap").reindex(faps)[col]
                ax.bar(np.arange(len(faps)) + k * width, vals, width, label=m,
                       color=colours[m])
            ax.set_xticks(np.arange(len(faps)) + 0.4 - width / 2)
            ax.set_xticklabels([f.replace("fap", "") for f in faps], fontsize=8)
            ax.set_ylabel("ACC" if col == "acc" else "normalised MSE")
            ax.set_title(f"{split}: {'ACC' if col == 'acc' else 'MSE'} per FAP")
            if col == "mse":
                ax.axhline(1.0, color="gray", lw=0.8, ls="--")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(methods), 6), fontsize=8)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    return fig


def png_bytes(fig) -> bytes:
    """A figure as PNG bytes (the figure is closed)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _table(df: pd.DataFrame) -> str:
    """A table's HTML (three decimals, no index)."""
    return df.to_html(index=False, float_format=lambda v: f"{v:.3f}", border=0,
                      classes="t", na_rep="")


def summary_table(metrics: pd.DataFrame, default: str) -> pd.DataFrame:
    """Mean ACC / MSE over FAPs of every method, validation and test side by side, with the
    amplitude and step ratios (:mod:`avmap.evaluation.scoring`) where the metrics have them."""
    values = [v for v in ("acc", "mse", "amplitude", "step_ratio") if v in metrics]
    m = metrics[metrics["fap"] == "mean"].pivot_table(index="method", columns="split",
                                                      values=values)
    names = {"acc": "ACC", "mse": "MSE", "amplitude": "amplitude", "step_ratio": "step ratio"}
    m.columns = [f"{names[a]} {s}" for a, s in m.columns]
    delay = metrics.groupby("method")["delay_ms"].first()
    m["delay (ms)"] = delay.reindex(m.index).map(
        lambda d: "offline" if np.isinf(d) else f"{d:.1f}")
    m = m.reset_index()
    m["method"] = m["method"].map(lambda x: f"{x} (default)" if x == default else x)
    sort = [c for c in m.columns if c.startswith("MSE validation")]
    return m.sort_values(sort or ["method"])


def _interval_table(ci: pd.DataFrame) -> pd.DataFrame:
    """Mean ACC and MSE with their intervals, and the paired ACC difference to the reference."""
    ref = ci["reference"].iloc[0]
    f = lambda v, lo, hi: f"{v:.3f} [{lo:.3f}, {hi:.3f}]"
    t = pd.DataFrame({"method": ci["method"], "split": ci["split"],
                      "ACC [95 %]": [f(*r) for r in ci[["acc", "acc_lo", "acc_hi"]].to_numpy()],
                      "MSE [95 %]": [f(*r) for r in ci[["mse", "mse_lo", "mse_hi"]].to_numpy()],
                      f"ACC - {ref} [95 %]": [f(*r) for r in
                                             ci[["d_acc", "d_acc_lo", "d_acc_hi"]].to_numpy()]})
    return t.sort_values(["split", "method"])


def _realism_table(stats: pd.DataFrame) -> pd.DataFrame:
    """The corpus statistics beside the real-speech reference (avmap.evaluation.corpus_stats)."""
    t = stats[["description", "value", "real_mean", "real_low", "real_high", "close"]].copy()
    t["close"] = t["close"].map({True: "yes", False: "NO"})
    t.columns = ["statistic", "this corpus", "real speech", "real low", "real high", "close"]
    return t


def _budget_table(metrics: pd.DataFrame) -> pd.DataFrame:
    """scoring.by_budget with readable budgets and delays."""
    t = scoring.by_budget(metrics)
    ms = lambda d: "offline" if np.isinf(d) else f"{d:.1f}"
    t["budget_ms"], t["delay_ms"] = t["budget_ms"].map(ms), t["delay_ms"].map(ms)
    return t.rename(columns={"budget_ms": "budget (ms)", "delay_ms": "delay (ms)"})


def _environment() -> jinja2.Environment:
    return jinja2.Environment(loader=jinja2.PackageLoader("avmap.report", "templates"),
                              autoescape=jinja2.select_autoescape(["html", "j2"]),
                              undefined=jinja2.StrictUndefined, trim_blocks=True)


def html_page(sections: list[tuple[str, str]], title: str, scripts: str = "") -> str:
    """A single self-contained page (``templates/page.html.j2``): title, a table of contents,
    the (heading, HTML body) sections and ``scripts``; no external resource."""
    return _environment().get_template("page.html.j2").render(
        title=title, sections=sections, scripts=scripts)


def _fmt_ms(d: float) -> str:
    return "offline" if np.isinf(d) else f"{d:.1f} ms"


def headline(metrics: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """Per delay budget, the best FHMM method against the best method of each baseline family
    (each chosen by validation ACC within the budget): a table and one sentence per budget."""
    new = "acc_new_speaker" in scoring.by_budget(metrics)
    t = scoring.by_budget(metrics).reindex(
        columns=["budget_ms", "family", "method", "delay_ms", "acc_test", "acc_validation",
                 "mse_test"] + (["acc_new_speaker"] if new else []))
    rows, sentences = [], []
    for budget, g in t.groupby("budget_ms", sort=True):
        fhmm = g[g["family"] == "FHMM"]
        base = g[g["family"] != "FHMM"]
        if fhmm.empty or base.empty:
            continue
        f = fhmm.iloc[0]
        parts = []
        for _, b in base.iterrows():
            d_test, d_val = (f[c] - b[c] for c in ("acc_test", "acc_validation"))
            row = {"budget": _fmt_ms(budget),
                   "best FHMM": f"{f['method']} ({_fmt_ms(f['delay_ms'])})",
                   "ACC test / val.": f"{f['acc_test']:.3f} / {f['acc_validation']:.3f}",
                   "MSE test": f["mse_test"],
                   "baseline": f"{b['method']} ({_fmt_ms(b['delay_ms'])})",
                   "ACC test / val. ": f"{b['acc_test']:.3f} / {b['acc_validation']:.3f}",
                   "MSE test ": b["mse_test"],
                   "FHMM - baseline ACC (test / val.)": f"{d_test:+.3f} / {d_val:+.3f}"}
            if new:
                row["ACC new speaker (FHMM / baseline)"] = (f"{f['acc_new_speaker']:.3f} / "
                                                           f"{b['acc_new_speaker']:.3f}")
            rows.append(row)
            if not (np.isfinite(d_test) and np.isfinite(d_val)):
                side = "not comparable (an ACC is undefined) with"
            elif (d_test > 0) == (d_val > 0):
                side = "ahead of" if d_test > 0 else "behind"
            else:
                side = (f"{'ahead of' if d_val > 0 else 'behind'} (validation) and "
                        f"{'ahead of' if d_test > 0 else 'behind'} (test)")
            parts.append(f"{side} {b['method']} ({d_test:+.3f} test, {d_val:+.3f} validation)")
        sentences.append(f"{'Offline' if np.isinf(budget) else f'Within {budget:g} ms'}: the "
                         f"best FHMM method, {f['method']}, is " + "; ".join(parts) + ".")
    return pd.DataFrame(rows), sentences


def shown_utterances(truth: pd.DataFrame) -> dict[str, str]:
    """The utterances the figures and players show: {"validation sentence": the first
    validation utterance (sorted by id), "test sentence": the first test one}."""
    picks = {}
    for split in ("validation", "test"):
        utts = sorted(truth.loc[truth["split"] == split, "utterance"].unique())
        if utts:
            picks[f"{split} sentence"] = utts[0]
    return picks


def _player(label: str, utt: str, truth: pd.DataFrame, preds: pd.DataFrame, wav,
            colours: dict[str, str], default: str) -> str:
    """The player of one utterance: its truth (NaN where invalid) and every method's FAPs."""
    t = truth[truth["utterance"] == utt].sort_values("frame")
    faps = [c for c in t.columns if c.startswith("fap")]
    gt = t[faps].to_numpy(float, copy=True)
    gt[~t["valid"].to_numpy(bool)] = np.nan
    p = preds[preds["utterance"] == utt]
    tracks = {m: g.sort_values("frame")[faps].to_numpy(float)
              for m, g in p.groupby("method", sort=True)}
    return player.player_html(f"{label}: {utt}", faps, gt, tracks, wav, colours, default)


@dataclass
class ReportInputs:
    """What a pipeline run gives the report.

    config : the run's configuration.
    frames_qc, training_qc : ``qc/frames.csv`` and ``qc/training.csv``.
    metrics : ``metrics.csv`` (with ``delay_ms``); default : the model set's default method.
    truth : the front end's frame tables; preds : every method's predictions (FAPU).
    animations, strips : {split: GIF / PNG bytes} of :mod:`avmap.output.render`.
    corpus_stats : :func:`avmap.evaluation.corpus_stats.compare`.
    intervals : :func:`avmap.evaluation.scoring.bootstrap` with a reference.
    wavs : {utterance: (samples, rate)} of the shown ones.
    mouth_cues : :func:`avmap.report.mouth_cues.evaluate`'s agreement table (empty for a
    corpus without phone alignments).
    adaptation : :func:`avmap.report.adaptation.curve` (empty without adaptation takes).
    """

    config: dict
    frames_qc: pd.DataFrame
    training_qc: pd.DataFrame
    metrics: pd.DataFrame
    default: str
    truth: pd.DataFrame
    preds: pd.DataFrame
    animations: dict = field(default_factory=dict)
    strips: dict = field(default_factory=dict)
    corpus_stats: pd.DataFrame | None = None
    intervals: pd.DataFrame | None = None
    wavs: dict = field(default_factory=dict)
    mouth_cues: pd.DataFrame | None = None
    adaptation: pd.DataFrame | None = None


def adaptation_table(curve: pd.DataFrame, metrics: pd.DataFrame) -> pd.DataFrame:
    """Mean ACC over FAPs of each method on the new speakers' takes (mean over speakers) per
    kind of adaptation (lips, voice) and count of adaptation takes, columns "n takes (s)"
    (0: as trained, shown with each kind), beside its within-speaker test ACC."""
    mean = adaptation_curve.by_kind(curve[curve["fap"] == "mean"])
    seconds = mean.groupby("takes")["seconds"].mean()
    table = mean.pivot_table(index=["adaptation", "method"], columns="takes", values="acc")
    table.columns = [f"{n} takes ({seconds[n]:.0f} s)" for n in table.columns]
    own = metrics[(metrics["fap"] == "mean") & (metrics["split"] == "test")]
    table["within speaker (test)"] = own.set_index("method")["acc"].reindex(
        table.index.get_level_values("method")).to_numpy()
    return table.round(3).reset_index()


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode()


def _qc_context(frames_qc: pd.DataFrame, training_qc: pd.DataFrame, default: str) -> dict:
    """The quality-control part of the report's context."""
    status = training_qc["status"].str.split().str[0].value_counts()
    ok = frames_qc["status"] == "ok"
    n_frames = int(frames_qc["frames"].sum())
    n_valid = n_frames - int(frames_qc["frames_invalid"].sum())
    splits = [s for s in corpus.SPLITS if s in set(frames_qc["split"])]
    takes = " / ".join(str(int((frames_qc["split"] == s).sum())) for s in splits)
    run = pd.DataFrame({
        "item": [f"utterances ({' / '.join(splits)})", "utterances failed in the front end",
                 "frames (valid)", "subsets trained", "sub-classes merged",
                 "visual classes left out", "subsets failed",
                 "component HMMs stopped at fhmm.n_iter unconverged (audio / visual)",
                 "default method"],
        "value": [takes, str(int((~ok).sum())), f"{n_frames} ({n_valid})",
                  str(int(status.get("trained", 0))), str(int(status.get("merged", 0))),
                  str(int(status.get("class", 0))), str(int(status.get("failed", 0))),
                  training.unconverged(training_qc), default]})
    qc_cols = ["gaps_filled", "long_gaps", "spikes_repaired", "nan_samples", "frames_invalid",
               "markers_dropped"]
    failed = frames_qc.loc[~ok, ["utterance", "error"]]
    neutral = None
    if "neutral_flag" in frames_qc:
        flag = frames_qc["neutral_flag"].fillna("")
        neutral = {"speech": int(flag.str.contains("speech").sum()),
                   "motion": int(flag.str.contains("motion").sum()), "takes": len(flag)}
    audio_notes = []
    if "wav_notes" in frames_qc:
        notes = frames_qc["wav_notes"].fillna("")
        audio_notes = [(n, int(notes.str.contains(key).sum())) for n, key in
                       (("resampled to the corpus rate", "resampled"),
                        ("truncated", "truncated"),
                        ("with float samples beyond +/-1", "beyond"))]
    return {"takes": takes, "split_names": " / ".join(s.replace("_", " ") for s in splits),
            "takes_total": len(frames_qc), "minutes": n_frames / 100 / 60,
            "run": _table(run), "qc_sum": _table(frames_qc[qc_cols].sum().to_frame("total").T),
            "failed": _table(failed) if len(failed) else "", "neutral": neutral,
            "audio_notes": audio_notes}


def build(inputs: ReportInputs) -> tuple[str, dict[str, bytes]]:
    """The report: (HTML page, {"traces": PNG bytes, "bars": PNG bytes}) for a run.

    Read top to bottom: the results at a glance (best FHMM method against the best baseline
    per delay budget), the figures, a player per shown utterance, then the detail (folded):
    tables, the ablation of every method (when the run computed more than the core set),
    corpus realism, QC, methods, per-FAP errors, the configuration. The figures and headline
    tables show the core set's methods (:data:`avmap.synthesis.methods.CORE`).
    """
    r = inputs
    core = r.metrics[r.metrics["method"].map(lambda m: registry.get(m).core)]
    evaluated = set(r.metrics["method"])
    methods_ = set(r.preds["method"].unique())
    shown = list(dict.fromkeys(m for m in (r.default, registry.PAPER, "ridge") if m in methods_))
    picks = shown_utterances(r.truth)
    pngs = {"traces": png_bytes(traces_figure(r.truth, r.preds, picks, shown)),
            "bars": png_bytes(bars_figure(core, sorted(set(core["method"]))))}
    colours = method_colours(evaluated | methods_)
    glance, sentences = headline(core)
    notes = pd.DataFrame({"method": [m for m in registry.REGISTRY if m in evaluated],
                          "core": ["yes" if registry.get(m).core else "" for m in
                                   registry.REGISTRY if m in evaluated],
                          "what it is": [registry.get(m).description for m in
                                         registry.REGISTRY if m in evaluated]})
    players = "".join(_player(label, utt, r.truth, r.preds, r.wavs[utt], colours, r.default)
                      for label, utt in picks.items() if utt in r.wavs)
    manifest = r.config.get("corpus", {}).get("manifest") or ""
    context = {
        "title": "avmap: speech-driven lips by Fused HMM inversion",
        "corpus": f"corpus {manifest}" if manifest else "the generated demo corpus",
        "default": r.default, "glance": _table(glance), "sentences": sentences,
        "traces_png": _b64(pngs["traces"]), "bars_png": _b64(pngs["bars"]),
        "colours": [(m, c) for m, c in colours.items() if m in set(core["method"])],
        "players": players,
        "animations": [(split, _b64(gif), _b64(r.strips[split]) if split in r.strips else "")
                       for split, gif in r.animations.items()],
        "summary": _table(summary_table(core, r.default)),
        "budget": _table(_budget_table(core)),
        "ablation": (_table(summary_table(r.metrics, r.default))
                     if len(evaluated) > len(set(core["method"])) else ""),
        "intervals": _table(_interval_table(r.intervals)) if r.intervals is not None else "",
        "reference": r.intervals["reference"].iloc[0] if r.intervals is not None else "",
        "realism": _table(_realism_table(r.corpus_stats)) if r.corpus_stats is not None else "",
        "realism_close": int(r.corpus_stats["close"].sum()) if r.corpus_stats is not None else 0,
        "realism_total": len(r.corpus_stats) if r.corpus_stats is not None else 0,
        "mouth_cues": (_table(r.mouth_cues) if r.mouth_cues is not None and len(r.mouth_cues)
                       else ""),
        "adaptation": (_table(adaptation_table(r.adaptation, r.metrics))
                       if r.adaptation is not None and len(r.adaptation) else ""),
        "notes": _table(notes),
        "deltas": r.config.get("frontend", {}).get("deltas", "centred"),
        "per_fap": _table(r.metrics.pivot_table(index=["method", "split"], columns="fap",
                                                values="mse").reset_index()),
        "config": json.dumps(r.config, indent=1),
        "scripts": player.script() if players else "",
        **_qc_context(r.frames_qc, r.training_qc, r.default),
    }
    return _environment().get_template("report.html.j2").render(**context), pngs
