"""Figures and the self-contained HTML report of a pipeline run."""
from __future__ import annotations

import base64
import html
import io
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from avmap import evaluate, features, player, training  # noqa: E402


#: Colour map of each method family: FHMM variants blue, regressions orange, GMMs green.
FAMILY_CMAPS = {"FHMM": "Blues", "regression": "Oranges", "GMM": "Greens"}


def method_colours(methods) -> dict[str, str]:
    """A colour (hex) per method: its family's hue (:data:`FAMILY_CMAPS`), a different shade
    per method of the family, the same for every figure and the player."""
    out = {}
    methods = sorted(set(methods))
    for fam, cmap in FAMILY_CMAPS.items():
        members = [m for m in methods if evaluate.family(m) == fam]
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
    """The paper's Fig. 2: ACC and normalised MSE per FAP, for validation and test."""
    splits = [s for s in ("validation", "test") if s in set(metrics["split"])]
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


def _img(data: bytes, kind: str = "png", cls: str = "") -> str:
    """An <img> holding PNG or GIF bytes inline (of CSS class ``cls``)."""
    return (f"<img class='{cls}' src='data:image/{kind};base64,"
            f"{base64.b64encode(data).decode()}'>")


def _table(df: pd.DataFrame) -> str:
    return df.to_html(index=False, float_format=lambda v: f"{v:.3f}", border=0,
                      classes="t", na_rep="")


def summary_table(metrics: pd.DataFrame, default: str) -> pd.DataFrame:
    """Mean ACC / MSE over FAPs of every method, validation and test side by side, with the
    amplitude and step ratios (:mod:`avmap.evaluate`) where the metrics have them."""
    values = [v for v in ("acc", "mse", "amplitude", "step_ratio") if v in metrics]
    m = metrics[metrics["fap"] == "mean"].pivot_table(index="method", columns="split",
                                                      values=values)
    names = {"acc": "ACC", "mse": "MSE", "amplitude": "amplitude", "step_ratio": "step ratio"}
    m.columns = [f"{names[a]} {s}" for a, s in m.columns]
    delay = metrics.groupby("method")["delay_ms"].first()
    m["delay (ms)"] = delay.reindex(m.index).map(lambda d: "offline" if np.isinf(d) else f"{d:.1f}")
    m = m.reset_index()
    m["method"] = m["method"].map(lambda x: f"{x} (default)" if x == default else x)
    sort = [c for c in m.columns if c.startswith("MSE validation")]
    return m.sort_values(sort or ["method"])


def _neutral_note(frames_qc: pd.DataFrame) -> str:
    """How many takes' neutral windows hold speech or lip motion (frames.neutral_check)."""
    if "neutral_flag" not in frames_qc:
        return ""
    flag = frames_qc["neutral_flag"].fillna("")
    speech, motion = flag.str.contains("speech").sum(), flag.str.contains("motion").sum()
    return (f"<p>Neutral window (<code>frontend.neutral_s</code>, assumed to show a face at "
            f"rest): speech in {speech} and lip motion in {motion} of {len(flag)} takes "
            "(<code>neutral_flag</code> in <code>qc/frames.csv</code>). FAPs are measured "
            "from that window, so such takes carry an offset no method can predict.</p>")


def _audio_note(frames_qc: pd.DataFrame) -> str:
    """How many takes' WAV files were resampled, truncated or beyond +/-1 (frames wav_notes)."""
    if "wav_notes" not in frames_qc:
        return ""
    notes = frames_qc["wav_notes"].fillna("")
    counts = [(n, int(notes.str.contains(key).sum())) for n, key in
              (("resampled to the corpus rate", "resampled"), ("truncated", "truncated"),
               ("with float samples beyond +/-1", "beyond"))]
    return ("<p>Audio: " + ", ".join(f"{c} of {len(notes)} takes {n}" for n, c in counts)
            + " (<code>wav_notes</code> in <code>qc/frames.csv</code>).</p>")


def _budget_table(metrics: pd.DataFrame) -> pd.DataFrame:
    """evaluate.by_budget with readable budgets and delays."""
    t = evaluate.by_budget(metrics)
    ms = lambda d: "offline" if np.isinf(d) else f"{d:.1f}"
    t["budget_ms"], t["delay_ms"] = t["budget_ms"].map(ms), t["delay_ms"].map(ms)
    return t.rename(columns={"budget_ms": "budget (ms)", "delay_ms": "delay (ms)"})


def _interval_table(ci: pd.DataFrame) -> str:
    """Mean ACC with its interval, and the paired ACC difference to the reference."""
    ref = ci["reference"].iloc[0]
    f = lambda v, lo, hi: f"{v:.3f} [{lo:.3f}, {hi:.3f}]"
    t = pd.DataFrame({"method": ci["method"], "split": ci["split"],
                      "ACC [95 %]": [f(*r) for r in ci[["acc", "acc_lo", "acc_hi"]].to_numpy()],
                      "MSE [95 %]": [f(*r) for r in ci[["mse", "mse_lo", "mse_hi"]].to_numpy()],
                      f"ACC - {ref} [95 %]": [f(*r) for r in
                                             ci[["d_acc", "d_acc_lo", "d_acc_hi"]].to_numpy()]})
    return ("<p>Takes resampled with replacement (the same draws for every method of a "
            f"split); the last column is each method's paired difference to {html.escape(ref)},"
            " the best baseline on validation ACC. An interval that holds 0 is a difference "
            "this corpus does not show.</p>" + _table(t.sort_values(["split", "method"])))


def _realism_section(stats: pd.DataFrame) -> str:
    """The corpus statistics beside the real-speech reference (avmap.corpus_stats)."""
    t = stats[["description", "value", "real_mean", "real_low", "real_high", "close"]].copy()
    t["close"] = t["close"].map({True: "yes", False: "NO"})
    t.columns = ["statistic", "this corpus", "real speech", "real low", "real high", "close"]
    return (f"<p>{int(stats['close'].sum())} of {len(stats)} statistics of this corpus fall "
            "within the range measured on real lip recordings (three speakers of an EMA "
            "corpus; within 25 % of the real mean where no range is known). A corpus far from "
            "real speech ranks methods differently than real speech does.</p>" + _table(t))


STYLE = """
body{font:15px/1.5 system-ui,-apple-system,'Segoe UI',sans-serif;color:#222;max-width:1100px;
margin:1.5em auto;padding:0 1em}
h1{font-size:1.6em;margin-bottom:.2em}h2{font-size:1.25em;margin-top:1.8em;
border-bottom:1px solid #ddd;padding-bottom:.2em}
p.lead{font-size:1.05em;color:#333}nav.toc{background:#f6f7f9;padding:.6em 1em;border-radius:6px}
nav.toc a{margin-right:1.2em;white-space:nowrap}
table.t{border-collapse:collapse;font-size:13px;margin:.5em 0}
table.t td,table.t th{padding:3px 9px;border-bottom:1px solid #e3e3e3;text-align:right}
table.t th{background:#f6f7f9}table.t td:first-child,table.t th:first-child{text-align:left}
img{max-width:100%;height:auto}img.fig{max-width:1000px;display:block}
details{margin:.6em 0}details>summary{cursor:pointer;font-weight:600}
.avmap-player{border:1px solid #ddd;border-radius:6px;padding:.6em;margin:1em 0;max-width:660px}
.avmap-player canvas{display:block;margin-top:.4em;max-width:100%}
.avmap-player audio{width:100%}.avmap-player .label{margin:0 0 .3em;font-weight:600}
.swatch{display:inline-block;width:.9em;height:.9em;border-radius:2px;margin-right:.3em;
vertical-align:-.1em}
"""


def html_page(sections: list[tuple[str, str]], title: str, lead: str = "",
              scripts: str = "") -> str:
    """A single self-contained page: title, ``lead`` paragraph, a table of contents, then the
    (heading, HTML body) sections and ``scripts`` (no external resource)."""
    anchors = [f"s{i}" for i in range(len(sections))]
    toc = "<nav class='toc'>" + "".join(f"<a href='#{a}'>{html.escape(h)}</a>"
                                        for a, (h, _) in zip(anchors, sections)) + "</nav>"
    body = "".join(f"<h2 id='{a}'>{html.escape(h)}</h2>{b}"
                   for a, (h, b) in zip(anchors, sections))
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>"
            f"{lead}{toc}{body}{scripts}</body></html>")


def _folded(summary: str, body: str) -> str:
    return f"<details><summary>{html.escape(summary)}</summary>{body}</details>"


def _fmt_ms(d: float) -> str:
    return "offline" if np.isinf(d) else f"{d:.1f} ms"


def headline(metrics: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """Per delay budget, the best FHMM method against the best method of each baseline family
    (each chosen by validation ACC within the budget): a table and one sentence per budget."""
    t = evaluate.by_budget(metrics).reindex(
        columns=["budget_ms", "family", "method", "delay_ms", "acc_test", "acc_validation",
                 "mse_test"])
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
            rows.append({"budget": _fmt_ms(budget),
                         "best FHMM": f"{f['method']} ({_fmt_ms(f['delay_ms'])})",
                         "ACC test / val.": f"{f['acc_test']:.3f} / {f['acc_validation']:.3f}",
                         "MSE test": f["mse_test"],
                         "baseline": f"{b['method']} ({_fmt_ms(b['delay_ms'])})",
                         "ACC test / val. ": f"{b['acc_test']:.3f} / {b['acc_validation']:.3f}",
                         "MSE test ": b["mse_test"],
                         "FHMM - baseline ACC (test / val.)": f"{d_test:+.3f} / {d_val:+.3f}"})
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


def build(config: dict, frames_qc: pd.DataFrame, training_qc: pd.DataFrame,
          metrics: pd.DataFrame, default: str, truth: pd.DataFrame, preds: pd.DataFrame,
          method_notes: dict[str, str], animations: dict[str, bytes] | None = None,
          strips: dict[str, bytes] | None = None, corpus_stats: pd.DataFrame | None = None,
          intervals: pd.DataFrame | None = None, wavs: dict[str, tuple] | None = None):
    """The report: (HTML page, {"traces": PNG bytes, "bars": PNG bytes}) for a run.

    Read top to bottom: the results at a glance (best FHMM method against the best baseline
    per delay budget), the figures, a player per shown utterance, then the detail (folded):
    tables, corpus realism, QC, methods, per-FAP errors, the configuration.

    corpus_stats: the corpus's comparison with real speech (:func:`avmap.corpus_stats.compare`);
    intervals: bootstrap intervals (:func:`avmap.evaluate.bootstrap`, with a reference).
    animations / strips: {split: GIF / PNG bytes} of :mod:`avmap.render`, embedded per split.
    wavs: {utterance: (samples, rate)} of the shown utterances, for the players.
    """
    deltas = config.get("frontend", {}).get("deltas", "centred")
    shown = [default, "fhmmi-middle", "ridge"]
    methods = set(preds["method"].unique())
    shown = list(dict.fromkeys(m for m in shown if m in methods))
    picks = shown_utterances(truth)
    pngs = {"traces": png_bytes(traces_figure(truth, preds, picks, shown)),
            "bars": png_bytes(bars_figure(metrics, sorted(set(metrics["method"]))))}
    colours = method_colours(set(metrics["method"]) | methods)
    status = training_qc["status"].str.split().str[0].value_counts()
    ok = frames_qc["status"] == "ok"
    n_frames = int(frames_qc["frames"].sum())
    n_valid = n_frames - int(frames_qc["frames_invalid"].sum())
    takes = " / ".join(str(int((frames_qc["split"] == s).sum()))
                       for s in ("train", "validation", "test"))
    manifest = config.get("corpus", {}).get("manifest") or ""
    corpus = f"corpus {html.escape(manifest)}" if manifest else "the generated demo corpus"
    run = pd.DataFrame({
        "item": ["utterances (train / validation / test)", "utterances failed in the front end",
                 "frames (valid)", "subsets trained", "sub-classes merged",
                 "visual classes left out", "subsets failed",
                 "component HMMs stopped at fhmm.n_iter unconverged (audio / visual)",
                 "default method"],
        "value": [takes, str(int((~ok).sum())), f"{n_frames} ({n_valid})",
                  str(int(status.get("trained", 0))), str(int(status.get("merged", 0))),
                  str(int(status.get("class", 0))), str(int(status.get("failed", 0))),
                  training.unconverged(training_qc), default]})
    glance, sentences = headline(metrics)
    lead = (f"<p class='lead'>Trained on {corpus}: {takes} takes (train / validation / test), "
            f"{n_frames / 100 / 60:.1f} minutes of audio; default method "
            f"<b>{html.escape(default)}</b>.</p>")
    qc_cols = ["gaps_filled", "long_gaps", "spikes_repaired", "nan_samples", "frames_invalid",
               "markers_dropped"]
    qc_sum = frames_qc[qc_cols].sum().to_frame("total").T
    failed = frames_qc.loc[~ok, ["utterance", "error"]]
    notes = pd.DataFrame({"method": list(method_notes), "what it is": list(method_notes.values())})
    per_fap = metrics.pivot_table(index=["method", "split"], columns="fap", values="mse")
    legend = "<p>" + " ".join(f"<span class='swatch' style='background:{c}'></span>"
                              f"{html.escape(m)}" for m, c in colours.items()) + \
        "</p><p>Colours by family: FHMM variants blue, regressions orange, GMMs green.</p>"
    players = "".join(_player(label, utt, truth, preds, wavs[utt], colours, default)
                      for label, utt in picks.items() if wavs and utt in wavs)
    sections = [
        ("Results at a glance", _table(glance) + "".join(f"<p>{html.escape(x)}</p>"
                                                         for x in sentences)
         + "<p>Each budget's methods are chosen by validation ACC; the test sentences are "
           "new to the models, so test is the honest figure for novel speech. Delay: "
           "algorithmic look-ahead to the last audio sample a frame needs.</p>"),
        ("Fig. 1: FAP 51 and 52, synthesis against ground truth",
         _img(pngs["traces"], cls="fig")),
        ("Fig. 2: ACC and MSE per FAP", _img(pngs["bars"], cls="fig") + legend),
        ("Watch and listen", "<p>Play, pause, seek or slow down the audio: the lips of ground "
         "truth (left) and of the chosen method (right) follow it, and the cursor moves on the "
         "FAP 52 (lower lip) trace.</p>" + players
         + "".join(_folded(f"GIF animation and frame strip, first {split} sentence",
                           _img(gif, "gif") + (_img(strips[split]) if strips and split in
                                               strips else ""))
                   for split, gif in (animations or {}).items())),
        ("Mean over FAPs", _table(summary_table(metrics, default)) + "<p>Amplitude: std of "
         "the output over std of the truth (flat output is well below 1). Step ratio: 95th "
         "percentile of the frame-to-frame change over the truth's (jumpy output is well "
         "above 1).</p>"),
        ("Detail", _folded("By delay budget: the best method of each family (on validation "
                           "ACC)", _table(_budget_table(metrics)))
         + (_folded("Uncertainty: 95 % bootstrap intervals over takes",
                    _interval_table(intervals)) if intervals is not None else "")
         + (_folded("How real is the corpus", _realism_section(corpus_stats))
            if corpus_stats is not None else "")
         + _folded("Quality control", _table(run) + _table(qc_sum)
                   + (_table(failed) if len(failed) else "<p>No utterance failed.</p>")
                   + _neutral_note(frames_qc) + _audio_note(frames_qc))
         + _folded("Methods", _table(notes) + "<p>Delay: algorithmic look-ahead from a frame's "
                   "time to the last audio sample it needs: window look-ahead, plus the "
                   "features' own (40 ms of delta / delta-delta context with centred deltas, "
                   f"none with causal ones; this run: {html.escape(str(deltas))} deltas) and "
                   "half the 25 ms analysis window. The validation split repeats the training "
                   "sentences (the paper's rep 5); the test sentences are new.</p>")
         + _folded("Normalised MSE per FAP", _table(per_fap.reset_index()))
         + _folded("Configuration", "<pre>" + html.escape(json.dumps(config, indent=1))
                   + "</pre>")),
    ]
    page = html_page(sections, "avmap: speech-driven lips by Fused HMM inversion", lead,
                     player.script() if players else "")
    return page, pngs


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
