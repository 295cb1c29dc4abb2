"""Which way of hearing with the encoder can stream: a window ridge on each, on a finished run.

    python benchmarks/live_encoder.py --results R [--chunkings 1.0/0.08,1.0/0.06]
        [--student] [--record]

R: a finished run whose frame tables hold the offline encoder's columns (``frontend.audio:
mfcc+whisper-base``: 4 s chunks, each state with >= 1 s of audio on both sides). For every
take (augmented copies too, their audio made again as the front end made it):

- ``sliding C/H``: the encoder's states by the live chunking (the last C s of audio encoded
  every H s, the states of the last hop kept: :class:`avmap.frontend.whisper.SlidingStates`),
  reduced by a PCA fitted on the training takes' states (no copies, as the pipeline's basis);
- ``student`` (with --student): the distillation a live front end could use instead: an MLP
  (one ReLU layer of 512, early stopping) from 350 ms of causal log-mel (frames t - 30 .. t + 4,
  every second one) to the offline reduced states, trained on the training takes and copies.

Each feature set drives the ridge baseline (:class:`avmap.synthesis.baselines.UtteranceRidge`, 13-frame
windows, penalty by cross-validation over takes) alone and beside the MFCCs; ACC (mean over
FAPs, :func:`avmap.evaluation.scoring.metrics`) on validation / test / new speakers. The cost
of each chunking: CPU seconds per second of audio for one stream (chunks encoded one at a time,
as live).
"""
import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402
import _run  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import yaml  # noqa: E402
from joblib import Parallel, delayed  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.evaluation import scoring  # noqa: E402
from avmap.frontend import features, frames, whisper  # noqa: E402
from avmap.synthesis import baselines  # noqa: E402

SPLITS = ("validation", "test", "new_speaker")
STUDENT_CONTEXT = np.arange(-30, 5, 2)          # log-mel frames around t the student hears


def causal_log_mel(x: np.ndarray) -> np.ndarray:
    """Whisper's log-mel (T, 80) of samples at 16 kHz as a stream can compute it: frame i from
    the 25 ms ending at sample 160 (i + 1), a fixed floor (10^-8) instead of the take's maximum."""
    x = np.concatenate([np.zeros(whisper.N_FFT - whisper.HOP), np.asarray(x, np.float64)])
    n = (len(x) - whisper.N_FFT) // whisper.HOP + 1
    idx = np.arange(whisper.N_FFT)[None] + whisper.HOP * np.arange(n)[:, None]
    power = np.abs(np.fft.rfft(x[idx] * np.hanning(whisper.N_FFT + 1)[:-1], axis=1)) ** 2
    mel = whisper.mel_filters() @ power.T
    return ((np.log10(np.maximum(mel, 1e-8)) + 4.0) / 4.0).T


def take_audio(results: Path, row, k: int, cfg) -> np.ndarray:
    x, rate = features.read_wav(results / "corpus" / row.wav)
    x, rate = features.to_rate(x, rate, cfg.audio_rate)
    if k:
        x = frames.augmented_audio(x, rate, row.utterance, cfg, k)[0]
    return features.to_rate(x, rate, whisper.RATE)[0]


def heard(results: Path, row, k: int, cfg, chunkings, student: bool) -> dict:
    """{name: states (S, 512) by each chunking, "mel": causal log-mel} of one take or copy."""
    x = take_audio(results, row, k, cfg)
    out = {}
    for c, h in chunkings:
        s = whisper.SlidingStates(chunk_s=c, hop_s=h)
        out[f"sliding {c:g}/{h:g}"] = np.concatenate([s.push(x), s.flush()])
    if student:
        out["mel"] = causal_log_mel(x)
    return out


def at_frames(states: np.ndarray, pca, times: np.ndarray) -> np.ndarray:
    z = pca.transform(states)
    t = np.arange(len(z)) * whisper.STATE_STEP_S
    return np.stack([np.interp(times, t, z[:, j]) for j in range(z.shape[1])], axis=1)


def chunk_cost(chunk_s: float, hop_s: float, seconds: float = 4.0) -> float:
    """CPU seconds per second of audio of one live stream by this chunking."""
    x = (0.1 * np.random.default_rng(0).standard_normal(int(seconds * whisper.RATE)))
    s = whisper.SlidingStates(chunk_s=chunk_s, hop_s=hop_s)
    hop = int(hop_s * whisper.RATE)
    s.push(x[:hop])
    t0 = time.process_time()
    for i in range(hop, len(x) - hop + 1, hop):
        s.push(x[i:i + hop])
    return (time.process_time() - t0) / (seconds - hop_s)


def ridge_acc(takes: dict, feats: dict, faps: list[str]) -> dict:
    """ACC per split of the ridge baseline on ``feats`` {utterance: (T, D)}."""
    train = [u for u, g in takes.items() if g["split"].iloc[0] == "train"]
    data = np.concatenate([feats[u] for u in train])
    mean, std = data.mean(0), np.maximum(data.std(0), 1e-6)
    x, y, groups = [], [], []
    source = {u: takes[u]["source"].iloc[0] for u in train}
    for i, u in enumerate(train):
        ok = takes[u]["valid"].to_numpy(bool)
        x.append(baselines.audio_windows((feats[u] - mean) / std)[ok])
        y.append(takes[u][faps].to_numpy()[ok])
        groups.append(np.full(ok.sum(), sorted(set(source.values())).index(source[u])))
    model = baselines.UtteranceRidge().fit(np.concatenate(x), np.concatenate(y),
                                           np.concatenate(groups))
    preds = [pd.DataFrame(model.predict(baselines.audio_windows((feats[u] - mean) / std)),
                          columns=faps).assign(utterance=u, frame=g["frame"].to_numpy(),
                                               method="ridge")
             for u, g in takes.items() if g["split"].iloc[0] in SPLITS]
    truth = pd.concat([g for g in takes.values() if g["split"].iloc[0] in SPLITS])
    m = scoring.metrics(pd.concat(preds), truth, faps)
    m = m[m["fap"] == "mean"].set_index("split")["acc"]
    return {s: float(m[s]) for s in SPLITS}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", required=True)
    ap.add_argument("--chunkings", default="1.0/0.08,1.0/0.06",
                    help="chunk/hop seconds of the sliding chunkings to try")
    ap.add_argument("--student", action="store_true")
    args = ap.parse_args()
    results = Path(args.results)
    run = yaml.safe_load((results.parent / "config.yaml").read_text())
    cfg = frames.FrontEndConfig.from_dict(run["frontend"])
    table = _run.tables(results)
    enc = [c for c in table.columns if c.startswith("w")]
    if not enc:
        raise SystemExit(f"{results}: the frame tables hold no encoder columns; run the "
                         "pipeline with frontend.audio: mfcc+whisper-base")
    faps = [c for c in table.columns if c.startswith("fap")]
    takes = {u: g.reset_index(drop=True) for u, g in table.groupby("utterance", sort=False)}
    rows = {r.utterance: r for r in corpus.read_manifest(results / "corpus" / "manifest.csv")}
    chunkings = [tuple(float(v) for v in c.split("/")) for c in args.chunkings.split(",")]
    jobs = [(u, rows[u.split(".aug")[0]], int(u.split(".aug")[1]) if ".aug" in u else 0)
            for u in takes]
    t0 = time.perf_counter()
    got = Parallel(n_jobs=2)(delayed(heard)(results, row, k, cfg, chunkings, args.student)
                             for _, row, k in jobs)
    print(f"{len(jobs)} takes and copies heard in {time.perf_counter() - t0:.0f} s")
    got = dict(zip(takes, got))
    train = [u for u, g in takes.items() if g["split"].iloc[0] == "train"]
    mfcc = {u: g[list(features.FEATURE_COLUMNS)].to_numpy() for u, g in takes.items()}
    sets = {"offline (4 s chunks 2 s apart)": {u: g[enc].to_numpy() for u, g in takes.items()}}
    from sklearn.decomposition import PCA
    for name in got[train[0]]:
        if name == "mel":
            continue
        pca = PCA(len(enc), svd_solver="full").fit(
            np.concatenate([got[u][name] for u in train if ".aug" not in u]))
        sets[name] = {u: at_frames(got[u][name], pca, takes[u]["time"].to_numpy())
                      for u in takes}
    if args.student:
        from sklearn.neural_network import MLPRegressor

        def context(u):
            mel, frame = got[u]["mel"], np.round((takes[u]["time"].to_numpy() -
                                                  features.WIN_S / 2) / features.STEP_S)
            j = np.clip(frame.astype(int)[:, None] + STUDENT_CONTEXT[None], 0, len(mel) - 1)
            return mel[j].reshape(len(j), -1)

        x = np.concatenate([context(u) for u in train])
        y = np.concatenate([sets["offline (4 s chunks 2 s apart)"][u] for u in train])
        xm, xs, ym, ys = x.mean(0), x.std(0) + 1e-6, y.mean(0), y.std(0) + 1e-6
        net = MLPRegressor(hidden_layer_sizes=(512,), alpha=1.0, max_iter=60,
                           early_stopping=True, random_state=0).fit((x - xm) / xs, (y - ym) / ys)
        sets["student (causal log-mel MLP)"] = {
            u: net.predict((context(u) - xm) / xs) * ys + ym for u in takes}
    print(f"ridge baseline ACC, validation / test / new speakers ({results})")
    print("| encoder columns | alone | beside the MFCCs | CPU s per s of audio, one stream |")
    print("|---|---|---|---|")
    acc = ridge_acc(takes, mfcc, faps)
    print(f"| none (MFCCs) | {' / '.join(f'{acc[s]:.3f}' for s in SPLITS)} | | 0.002 |")
    for name, f in sets.items():
        alone = ridge_acc(takes, f, faps)
        both = ridge_acc(takes, {u: np.hstack([mfcc[u], f[u]]) for u in takes}, faps)
        cost = f"{chunk_cost(*map(float, name.split()[1].split('/'))):.3f}" \
            if name.startswith("sliding") else ""
        print(f"| {name} | {' / '.join(f'{alone[s]:.3f}' for s in SPLITS)} | "
              f"{' / '.join(f'{both[s]:.3f}' for s in SPLITS)} | {cost} |")


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
