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

from avmap import evaluate, features, training  # noqa: E402


def traces_figure(truth: pd.DataFrame, preds: pd.DataFrame, utterances: dict[str, str],
                  methods: list[str], faps=("fap51", "fap52")):
    """The paper's Fig. 1: FAP traces, synthesis against ground truth.

    utterances: {label: utterance id}, one column of panels each; one row per FAP.
    """
    fig, axes = plt.subplots(len(faps), len(utterances), figsize=(6 * len(utterances), 5),
                             squeeze=False, sharex="col")
    for j, (label, utt) in enumerate(utterances.items()):
        t = truth[truth["utterance"] == utt].sort_values("frame")
        for i, f in enumerate(faps):
            ax = axes[i, j]
            ax.plot(t["time"], t[f].where(t["valid"]), color="black", lw=2, label="ground truth")
            for m in methods:
                p = preds[(preds["utterance"] == utt) & (preds["method"] == m)].sort_values("frame")
                ax.plot(features.frame_times(len(p)), p[f], lw=1, label=m)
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
    for j, split in enumerate(splits):
        for i, col in enumerate(("acc", "mse")):
            ax = axes[i, j]
            for k, m in enumerate(methods):
                sel = metrics[(metrics["split"] == split) & (metrics["method"] == m)]
                vals = sel.set_index("fap").reindex(faps)[col]
                ax.bar(np.arange(len(faps)) + k * width, vals, width, label=m)
            ax.set_xticks(np.arange(len(faps)) + 0.4 - width / 2)
            ax.set_xticklabels([f.replace("fap", "") for f in faps], fontsize=8)
            ax.set_ylabel("ACC" if col == "acc" else "normalised MSE")
            ax.set_title(f"{split}: {'ACC' if col == 'acc' else 'MSE'} per FAP")
            if col == "mse":
                ax.axhline(1.0, color="gray", lw=0.8, ls="--")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(methods), fontsize=8)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return fig


def png_bytes(fig) -> bytes:
    """A figure as PNG bytes (the figure is closed)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _img(data: bytes, kind: str = "png") -> str:
    """An <img> holding PNG or GIF bytes inline."""
    return f"<img src='data:image/{kind};base64,{base64.b64encode(data).decode()}'>"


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


def html_page(sections: list[tuple[str, str]], title: str) -> str:
    """A single self-contained page from (heading, HTML body) sections."""
    style = ("body{font-family:sans-serif;max-width:1300px;margin:2em auto;line-height:1.4}"
             "table.t{border-collapse:collapse;font-size:13px}"
             "table.t td,table.t th{padding:2px 8px;border-bottom:1px solid #ddd;text-align:right}"
             "img{max-width:100%}")
    body = "".join(f"<h2>{html.escape(h)}</h2>{b}" for h, b in sections)
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{style}</style></head><body><h1>{html.escape(title)}</h1>"
            f"{body}</body></html>")


def build(config: dict, frames_qc: pd.DataFrame, training_qc: pd.DataFrame,
          metrics: pd.DataFrame, default: str, truth: pd.DataFrame, preds: pd.DataFrame,
          method_notes: dict[str, str], animations: dict[str, bytes] | None = None,
          strips: dict[str, bytes] | None = None, corpus_stats: pd.DataFrame | None = None,
          intervals: pd.DataFrame | None = None):
    """The report: (HTML page, {"traces": PNG bytes, "bars": PNG bytes}) for a run.

    corpus_stats: the corpus's comparison with real speech (:func:`avmap.corpus_stats.compare`);
    intervals: bootstrap intervals (:func:`avmap.evaluate.bootstrap`, with a reference).

    animations / strips: {split: GIF / PNG bytes} of :mod:`avmap.render`, embedded per split.
    """
    deltas = config.get("frontend", {}).get("deltas", "centred")
    shown = [default, "fhmmi-middle", "ridge"]
    shown = list(dict.fromkeys(m for m in shown if m in set(preds["method"])))
    picks = {}
    for split in ("validation", "test"):
        utts = sorted(truth.loc[truth["split"] == split, "utterance"].unique())
        if utts:
            picks[f"{split} sentence"] = utts[0]
    pngs = {"traces": png_bytes(traces_figure(truth, preds, picks, shown)),
            "bars": png_bytes(bars_figure(metrics, sorted(set(metrics["method"]))))}
    status = training_qc["status"].str.split().str[0].value_counts()
    ok = frames_qc["status"] == "ok"
    n_frames = int(frames_qc["frames"].sum())
    n_valid = n_frames - int(frames_qc["frames_invalid"].sum())
    run = pd.DataFrame({
        "item": ["utterances (train / validation / test)", "utterances failed in the front end",
                 "frames (valid)", "subsets trained", "sub-classes merged",
                 "visual classes left out", "subsets failed",
                 "component HMMs stopped at fhmm.n_iter unconverged (audio / visual)",
                 "default method"],
        "value": [" / ".join(str(int((frames_qc["split"] == s).sum()))
                             for s in ("train", "validation", "test")),
                  str(int((~ok).sum())),
                  f"{n_frames} ({n_valid})",
                  str(int(status.get("trained", 0))), str(int(status.get("merged", 0))),
                  str(int(status.get("class", 0))), str(int(status.get("failed", 0))),
                  training.unconverged(training_qc), default]})
    qc_cols = ["gaps_filled", "long_gaps", "spikes_repaired", "nan_samples", "frames_invalid",
               "markers_dropped"]
    qc_sum = frames_qc[qc_cols].sum().to_frame("total").T
    failed = frames_qc.loc[~ok, ["utterance", "error"]]
    notes = pd.DataFrame({"method": list(method_notes), "what it is": list(method_notes.values())})
    per_fap = metrics.pivot_table(index=["method", "split"], columns="fap", values="mse")
    sections = [
        ("What was run", _table(run) + "<pre>" + html.escape(json.dumps(config, indent=1))
         + "</pre>"),
        *([("How real is the corpus", _realism_section(corpus_stats))]
          if corpus_stats is not None else []),
        ("Quality control", _table(qc_sum) + (_table(failed) if len(failed) else
                                              "<p>No utterance failed.</p>")
         + _neutral_note(frames_qc) + _audio_note(frames_qc)),
        ("Methods", _table(notes) + "<p>Delay: algorithmic look-ahead from a frame's time to "
         "the last audio sample it needs: window look-ahead, plus the features' own (40 ms of "
         "delta / delta-delta context with centred deltas, none with causal ones; this run: "
         f"{html.escape(str(deltas))} deltas) and half the 25 ms analysis window. "
         "The validation split "
         "repeats the training sentences (the paper's rep 5); the test sentences are new, so "
         "test is the honest figure for novel speech.</p>"),
        ("By delay budget: the best method of each family (on validation ACC)",
         _table(_budget_table(metrics))),
        *([("Uncertainty: 95 % bootstrap intervals over takes", _interval_table(intervals))]
          if intervals is not None else []),
        ("Mean over FAPs", _table(summary_table(metrics, default)) + "<p>Amplitude: std of "
         "the output over std of the truth (flat output is well below 1). Step ratio: 95th "
         "percentile of the frame-to-frame change over the truth's (jumpy output is well "
         "above 1).</p>"),
        ("Fig. 1: FAP 51 and 52, synthesis against ground truth",
         _img(pngs["traces"])),
        ("Fig. 2: ACC and MSE per FAP", _img(pngs["bars"])),
        *[(f"Lip animation, first {split} sentence: ground truth and the default method",
           _img(gif, "gif") + (_img(strips[split]) if strips and split in strips else ""))
          for split, gif in (animations or {}).items()],
        ("Normalised MSE per FAP", _table(per_fap.reset_index())),
    ]
    return html_page(sections, "avmap: speech-driven lips by Fused HMM inversion"), pngs
