"""The ``avmap`` command line.

Each command imports what it needs when it runs (the parser needs only the method registry):
``avmap --help`` does not load numpy's, scipy's or matplotlib's stacks.
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

from avmap.synthesis import methods

if TYPE_CHECKING:
    from avmap.app import modelset
    from avmap.synthesis import synthesize

#: The paper's corpus size: 129 sentences x 5 repetitions + 9 test sentences (about 3000 s).
PAPER_SCALE = {"sentences": 129, "repetitions": 5, "test_sentences": 9}


def _demo_corpus(args) -> int:
    from avmap import corpus
    from avmap.demo import generator

    settings = dict(PAPER_SCALE) if args.paper_scale else {}
    for key in ("seed", "sentences", "repetitions", "test_sentences", "mocap_rate",
                "audio_rate", "marker_set", "realism"):
        value = getattr(args, key)
        if value is not None:
            settings[key] = value
    if args.label:
        pairs = [item.partition("=") for item in args.label]
        bad = [a for a, eq, b in pairs if not (eq and a and b)]
        if bad:
            raise ValueError(f"--label takes FDP=LABEL, e.g. 8.1=UpperLip; got {bad}")
        settings["labels"] = {a: b for a, _, b in pairs}
    cfg = generator.DemoConfig.from_dict(settings)
    t0 = time.perf_counter()
    manifest = generator.generate(args.out_dir, cfg)
    n = len(corpus.read_manifest(manifest))
    print(f"{n} utterances written to {manifest} in {time.perf_counter() - t0:.1f} s")
    return 0


def _read_at_model_rate(wav, norm: dict):
    """A WAV's samples at the sample rate the models were trained on (resampled if needed)."""
    from avmap.frontend import features

    x, rate = features.read_wav(wav, allow_silent=True)
    y, new = features.to_rate(x, rate, norm.get("audio_rate"))
    _say_resampled(wav, rate, norm)
    return y, new


def _say_resampled(wav, rate: int, norm: dict) -> None:
    """Say on stderr when the audio's rate is not the models' (it is resampled to theirs)."""
    new = norm.get("audio_rate") or rate
    if new != rate:
        print(f"{wav}: resampled from {rate} Hz to the models' {new} Hz", file=sys.stderr)


def _silent(wav, level: float) -> bool:
    """Whether the clip holds no sound: the level of its loudest window, ``level`` (dBFS),
    below :data:`avmap.frontend.features.SILENCE_DBFS`. Its output is then the face at rest
    (every FAP 0, the neutral face), said on stderr."""
    from avmap.frontend import features

    if level >= features.SILENCE_DBFS:
        return False
    print(f"{wav}: no sound (loudest window {level:.0f} dBFS, below "
          f"{features.SILENCE_DBFS:g}): the face at rest", file=sys.stderr)
    return True


#: Output extensions of each ``avmap synthesize --format``.
FORMATS = {"faps": (".csv", ".parquet", ".fap"),
           "rhubarb": (".tsv", ".txt", ".json", ".xml", ".dat"), "arkit": (".csv",)}


def _check_output(path, fps: int | None = None, block: int | None = None,
                  kind: str = "faps", jobs: int | None = None) -> None:
    """Refuse output options before any work: an extension the format does not write (FAP
    streams: .csv / .parquet / .fap; Rhubarb cues: .tsv / .txt / .json / .xml / .dat; ARKit:
    .csv), a
    folder that does not exist, a frame rate outside 1..1000, a block or jobs below 1."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS[kind]:
        raise ValueError(f"--out {path}: --format {kind} writes {' / '.join(FORMATS[kind])}")
    if not path.parent.is_dir():
        raise ValueError(f"--out {path}: folder {path.parent} does not exist")
    if fps is not None and not 1 <= fps <= 1000:
        raise ValueError(f"--fps {fps}: the frame rate must be 1..1000 frames per second")
    if block is not None and block < 1:
        raise ValueError(f"--block {block}: a block holds at least 1 frame")
    if jobs is not None and jobs < 1:
        raise ValueError(f"--jobs {jobs}: at least 1 thread")


def _synthesis_settings(ms: modelset.ModelSet, args) -> synthesize.SynthesisConfig:
    """The model set's synthesis settings (the pipeline's), with the flags given overriding,
    checked as the pipeline checks its config (:meth:`SynthesisConfig.from_dict`)."""
    from avmap.synthesis import synthesize

    given = {key: getattr(args, key) for key in ("k1", "k2", "max_iter", "tol")
             if getattr(args, key, None) is not None}
    try:
        return synthesize.SynthesisConfig.from_dict({**dataclasses.asdict(ms.synthesis), **given})
    except ValueError as exc:
        raise ValueError(f"{exc} (given by --k1 / --k2 / --max-iter / --tol or the model "
                         "set's synthesis.json)") from None


def _check_em_flags(args) -> None:
    """Refuse EM settings that cannot work, before any work."""
    if args.max_iter is not None and args.max_iter < 1:
        raise ValueError(f"--max-iter {args.max_iter}: the EM needs at least 1 iteration")
    if args.tol is not None and not args.tol > 0:
        raise ValueError(f"--tol {args.tol}: the EM's tolerance must be > 0")
    for key in ("k1", "k2"):
        value = getattr(args, key)
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise ValueError(f"--{key} {value}: an EM weight must be a finite number >= 0")
    if args.k1 is not None and args.k2 is not None and args.k1 + args.k2 <= 0:
        raise ValueError(f"--k1 {args.k1} --k2 {args.k2}: at least one EM weight must be "
                         "positive (only k1 : k2 matters)")


def _em_flags(p) -> None:
    """The inversion's settings a synthesis command may override."""
    p.add_argument("--k1", type=float,
                   help="weight of the coupling term (default: the pipeline's synthesis.k1)")
    p.add_argument("--k2", type=float,
                   help="weight of the visual HMM term (default: the pipeline's synthesis.k2)")
    p.add_argument("--max-iter", type=int,
                   help="EM iterations per window at most (default: the pipeline's "
                        "synthesis.max_iter; fewer is faster, see the README's speed table)")
    p.add_argument("--tol", type=float,
                   help="the EM stops when no coordinate moves more, in standardised units "
                        "(default: the pipeline's synthesis.tol)")


def _guard(wav, ms, score, silent: bool) -> None:
    """Say on stderr, in one line, when the voice of ``wav`` (its voice score, a callable) is
    unlike every training voice of the model set (:mod:`avmap.synthesis.guard`)."""
    from avmap.synthesis import guard

    line = None if silent else guard.warning(score(), ms.voice)
    if line:
        print(f"{wav}: {line}", file=sys.stderr)


def _write_tracks(path, columns: list[str], blocks, total: int, fps: int | None = None) -> int:
    """:func:`avmap.output.tables.write_tracks`, saying on stderr how many values a ``.fap``
    file had filled in short gaps; returns the frames written."""
    from avmap.output import fapfile, tables

    n, filled = tables.write_tracks(path, columns, blocks, total, fps)
    if filled:
        print(f"{path}: {filled} FAP values in gaps of up to {fapfile.MAX_FILL_FRAMES} frames "
              "interpolated (players read a missing value as neutral)", file=sys.stderr)
    return n


def _arkit_weights(spill, heard, ms, faps: list[str], fps: int, block: int):
    """ARKit weights, a block at a time, of the FAPs (T, F) float64 in the file ``spill``
    of the take ``heard`` (:class:`avmap.app.pipeline.Listening`, read to its end): their
    calibration's rest pose the mean of the take's leading pause (the calibration's own
    rest pose for a silent take), the FAPs read back in blocks of ``block`` frames."""
    import numpy as np

    from avmap.frontend import features
    from avmap.output import arkit, tables

    width, total = len(faps), heard.frames

    def rows(a: int, b: int) -> np.ndarray:
        spill.seek(a * width * 8)
        return np.frombuffer(spill.read((b - a) * width * 8), np.float64).reshape(-1, width)

    if heard.silent:                     # the face at rest: the calibration's rest pose
        rest = np.array([ms.arkit["rest"][c] for c in faps])
        cal, read = ms.arkit, lambda a, b: np.tile(rest, (b - a, 1))
    else:
        speech = features.speech_frames(heard.energy)
        k = int(arkit.leading_pause(speech).sum())           # the pause is a prefix
        cal = arkit.take_calibration(dict(zip(faps, rows(0, k).T)), speech[:k], ms.arkit)
        read = rows
    spans = (read(a, min(total, a + block)) for a in range(0, total, block))
    for _, values in tables.resampled(spans, total, fps):
        yield arkit.arkit_weights(dict(zip(faps, values.T)), cal)


def _synthesize(args) -> int:
    import numpy as np

    from avmap.app import modelset, pipeline
    from avmap.output import arkit, rhubarb

    _check_output(args.out, args.fps, args.block, args.format, args.jobs)
    _check_em_flags(args)
    ms = modelset.open_model_set(args.models)
    if args.format == "arkit" and ms.arkit is None:
        raise ValueError(f"{args.models}: no {arkit.FILE} (the pipeline's exports rule "
                         "writes it): rerun the pipeline for ARKit weights")
    method, why = pipeline.method_for(ms, args.method)
    if why:
        print(why, file=sys.stderr)
    cfg = _synthesis_settings(ms, args)
    t0 = time.perf_counter()
    warn = lambda line: print(line, file=sys.stderr)
    with pipeline.Listening(ms, args.wav, vtln_search=args.vtln) as heard:  # block by block
        _say_resampled(args.wav, heard.file_rate, ms.norm)
        if args.vtln:
            print(f"{args.wav}: vocal-tract length warp {heard.warp:.2f} (the most likely "
                  "under the audio models)", file=sys.stderr)
        long_input = heard.frames > args.block

        def progress(done, total):
            if long_input:
                print(f"synthesising {args.wav}: {done / 100:.1f} of {total / 100:.1f} s of "
                      f"audio ({100 * done / total:.0f} %)", file=sys.stderr, flush=True)

        faps = ms.standardiser.visual_columns
        blocks = lambda: pipeline.fap_blocks(ms, heard, method, cfg, args.block, args.jobs,
                                             progress)
        if args.format == "rhubarb":
            labels = pipeline.mouth_shapes(ms, heard, args.jobs, warn, method, cfg)
            cues = rhubarb.cues_from_frames(labels, heard.duration_s, args.extended_shapes)
            kind = Path(args.out).suffix.lower().lstrip(".").replace("txt", "tsv")
            rhubarb.write_cues(args.out, cues, kind, args.wav, args.extended_shapes)
            what = f"{len(cues)} Rhubarb mouth cues"
        elif args.format == "arkit":
            fps = args.fps or 60
            with tempfile.TemporaryFile() as spill:   # the take's FAPs, read back twice
                for block in blocks():
                    spill.write(np.ascontiguousarray(block, np.float64).tobytes())
                n = arkit.write_live_link_csv(args.out, _arkit_weights(
                    spill, heard, ms, faps, fps, args.block), fps)
            what = f"{n} frames of ARKit blendshape weights at {fps} fps"
        else:
            n = _write_tracks(args.out, faps, blocks(), heard.frames, args.fps)
            what = f"{n} frames of {len(faps)} FAPs ({', '.join(faps)})"
    _silent(args.wav, heard.peak_dbfs)
    line = heard.voice_warning()
    if line:
        print(f"{args.wav}: {line}", file=sys.stderr)
    took = time.perf_counter() - t0
    print(f"{what} to {args.out}; method {method}; {heard.duration_s:.1f} s of audio in "
          f"{took:.1f} s")
    return 0


def _serve(args) -> int:
    from avmap.live import server

    if not 1 <= args.port <= 65535:
        raise ValueError(f"--port {args.port}: a TCP port is 1..65535")
    if args.max_connections < 1 or args.workers < 1:
        raise ValueError(f"--max-connections {args.max_connections}, --workers "
                         f"{args.workers}: at least 1")
    server.serve(args.models, args.host, args.port, args.method, args.allow_origin,
                 args.max_connections, args.workers, args.adapt_voice)
    return 0


def _stream(args) -> int:
    import numpy as np

    from avmap.app import modelset
    from avmap.frontend import features
    from avmap.synthesis import stream

    _check_output(args.out)
    _check_em_flags(args)
    if not (math.isfinite(args.chunk_ms) and args.chunk_ms > 0):
        raise ValueError(f"--chunk-ms {args.chunk_ms}: a chunk holds some audio (a finite "
                         "number of ms > 0)")
    ms = modelset.open_model_set(args.models)
    x, rate = _read_at_model_rate(args.wav, ms.norm)
    synth = stream.StreamingSynthesizer(ms.bank, ms.norm, rate, _synthesis_settings(ms, args),
                                        args.method or ms.stream_method, ms.window,
                                        ms.hybrid(), adapt_voice=args.adapt_voice)
    chunk = max(1, int(round(args.chunk_ms / 1000 * rate)))
    rows, compute = [], []
    for i in range(0, len(x), chunk):
        t0 = time.perf_counter()
        rows += synth.push(x[i:i + chunk])
        compute.append(time.perf_counter() - t0)
    rows += synth.flush()
    values = np.stack([v for _, v in rows])
    silent = _silent(args.wav, features.peak_dbfs(x, rate))
    _guard(args.wav, ms, synth.voice_score, silent)
    if silent:
        values = np.zeros_like(values)
    _write_tracks(args.out, synth.faps, [values], len(values))
    c = np.array(compute) * 1000
    print(f"{len(rows)} frames to {args.out}; algorithmic delay {synth.delay_ms:.1f} ms; "
          f"compute per "
          f"{args.chunk_ms:g} ms chunk p50 {np.percentile(c, 50):.2f} ms, "
          f"p99 {np.percentile(c, 99):.2f} ms")
    return 0


def _check_render_flags(args) -> None:
    """Refuse a frame rate, time span or strip that cannot be drawn, before any work."""
    if not 1 <= args.fps <= 1000:
        raise ValueError(f"--fps {args.fps}: the frame rate must be 1..1000")
    if not (math.isfinite(args.start) and args.start >= 0):
        raise ValueError(f"--start {args.start}: a time (s) >= 0")
    if args.end is not None and not (math.isfinite(args.end) and args.end > args.start):
        raise ValueError(f"--end {args.end}: after --start {args.start}")
    if args.strip_frames < 1:
        raise ValueError(f"--strip-frames {args.strip_frames}: at least 1 frame")


def _render(args) -> int:
    import numpy as np

    from avmap.frontend import features
    from avmap.output import render

    _check_render_flags(args)
    tracks = [("synthesis", *render.load_tracks(args.faps, args.utterance))]
    if args.truth:
        truth_utt = args.truth_utterance or (args.utterance or "").partition(":")[0] or None
        tracks.insert(0, ("ground truth", *render.load_tracks(args.truth, truth_utt)))
    wav = features.read_wav(args.wav) if args.wav else None
    if args.out:
        n = render.animate(tracks, args.out, args.fps, wav, args.start, args.end)
        print(f"{n} frames at {args.fps} fps to {args.out}")
    if args.strip:
        end = args.end or min(t[-1] for _, t, _ in tracks)
        times = np.linspace(args.start, end, args.strip_frames + 2)[1:-1]
        render.strip(tracks, args.strip, times)
        print(f"frame strip of {len(times)} frames to {args.strip}")
    if not (args.out or args.strip):
        raise ValueError("nothing to do: give --out (GIF / MP4) and/or --strip (PNG)")
    return 0


def _say(args) -> int:
    """Speak a text with espeak-ng into a WAV: new audio to drive a face with, in any of
    espeak-ng's languages."""
    from avmap.demo import generator, tts

    speech = tts.Espeak(args.voice).synthesize(args.text, args.wpm)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    generator.write_wav(Path(args.out), speech.audio, speech.rate)
    print(f"{len(speech.audio) / speech.rate:.2f} s of {args.voice} speech at {speech.rate} Hz "
          f"to {args.out}")
    return 0


def _adapt(args) -> int:
    from avmap import settings
    from avmap.app import adaptation, modelset
    from avmap.frontend import features, frames

    given = {"fhmm_tau": args.fhmm_tau, "audio": args.audio, "voice": args.audio}
    cfg = adaptation.AdaptationConfig.from_dict({k: v for k, v in given.items()
                                                 if v is not None})
    ms = modelset.open_model_set(args.models)
    if args.wav:
        fs, n_takes = adaptation.voice_takes(ms, args.wav), len(args.wav)
    else:
        front = None
        if args.config:
            front = frames.FrontEndConfig.from_dict(
                settings.read_yaml(args.config).get("frontend"))
        fs, qc = adaptation.corpus_takes(ms, args.corpus, args.speaker, args.takes, front)
        failed = qc[qc["status"] != "ok"]
        for utt, err in zip(failed["utterance"], failed["error"]):
            print(f"avmap adapt: {utt} left out: {err}", file=sys.stderr)
        n_takes = len(qc)
    adapted = adaptation.adapt(ms, fs, cfg, lips=not args.wav)
    out = adaptation.save(ms, adapted, args.out)
    r = adapted.report
    seconds = sum(map(len, fs.valid)) * features.STEP_S
    parts = [f"adapted to {', '.join(r['speakers'])}: {len(fs.utterances)} of {n_takes} takes "
             f"({seconds:.1f} s)"]
    if "fmllr" in r:
        f = r["fmllr"]
        parts.append(f"audio transform {f['kind']}: log-likelihood per frame "
                     f"{f['loglik_before']:.2f} -> {f['loglik_after']:.2f}")
    if r["lips"]:
        reg = r["regression"]
        parts.append(f"regression prior tau {reg['tau']:g} frames (held-out MSE over "
                     f"{r['folds']} folds {reg['cv_mse']:.3f}, as trained "
                     f"{reg['trained_mse']:.3f}); {r['subsets_adapted']} of "
                     f"{r['subsets']} subsets adapted")
    print("; ".join(parts) + f"; model set in {out}")
    return 0


def _corpus_stats(args) -> int:
    from avmap.evaluation import corpus_stats

    table = corpus_stats.from_files(args.frames, args.manifest)
    print(corpus_stats.format_table(table))
    print(f"{int(table['close'].sum())} of {len(table)} statistics close to real speech "
          "(within the range over the reference speakers, or 25 % of their mean)")
    if args.out:
        table.to_csv(args.out, index=False)
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["rhubarb"]:             # Rhubarb's own flags, parsed by its parser
        from avmap.app import rhubarb_cli

        return rhubarb_cli.main(argv[1:])
    parser = argparse.ArgumentParser(prog="avmap", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log more")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo-corpus", help="generate the demo talking-face corpus (C3D + WAV)")
    p.add_argument("out_dir")
    p.add_argument("--seed", type=int)
    p.add_argument("--sentences", type=int, help="training sentences S (x repetitions)")
    p.add_argument("--repetitions", type=int, help="repetitions per sentence (last = validation)")
    p.add_argument("--test-sentences", type=int, help="other sentences M for the test split")
    p.add_argument("--mocap-rate", type=float, help="marker sampling rate in Hz (default 75)")
    p.add_argument("--audio-rate", type=int, help="WAV sample rate in Hz (default 44100)")
    p.add_argument("--marker-set", choices=["full", "reduced"],
                   help="full: 50 FDP markers with head markers; reduced: 8.1-8.4 only")
    p.add_argument("--label", action="append", metavar="FDP=LABEL",
                   help="write this marker label for an FDP in the C3D files (repeatable)")
    p.add_argument("--paper-scale", action="store_true",
                   help="the paper's size: 129 sentences x 5 + 9 test sentences")
    p.add_argument("--realism", choices=["realistic", "clean"],
                   help="realistic (default): styles, take variation, independent "
                        "articulators, anticipation, posture, loose coupling; clean: none")
    p.set_defaults(func=_demo_corpus)
    p = sub.add_parser("corpus-stats", help="how much a corpus behaves like real speech: its "
                                            "statistics beside real-speech reference figures")
    p.add_argument("--frames", nargs="+", required=True,
                   help="the front end's frame tables (a pipeline's results/frames folder)")
    p.add_argument("--manifest", required=True, help="the corpus manifest.csv")
    p.add_argument("--out", help="also write the table as CSV")
    p.set_defaults(func=_corpus_stats)
    p = sub.add_parser("adapt", help="adapt a trained model set to a new speaker: to a face "
                                     "from a few takes of its lips (--corpus), or to a voice "
                                     "from its recordings alone (--wav)")
    p.add_argument("--models", required=True,
                   help="a trained model set (a pipeline's results/models)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--corpus",
                     help="a corpus manifest.csv whose adaptation takes are the new speaker's")
    src.add_argument("--wav", nargs="+",
                     help="recordings of the new voice (no lips: its audio transform only)")
    p.add_argument("--out", required=True, help="folder for the adapted model set")
    p.add_argument("--speaker", help="whose adaptation takes (needed when there are several)")
    p.add_argument("--takes", type=int, help="use the first N of them (default: all)")
    p.add_argument("--config", help="the corpus's config.yaml (its frontend section: marker "
                                    "labels, head markers, ...; default: the defaults)")
    p.add_argument("--fhmm-tau", type=float,
                   help="relevance (frames) of the Fused HMMs' trained visual and coupling "
                        "means; 0 leaves them as trained (default: config.yaml's "
                        "adaptation.fhmm_tau)")
    p.add_argument("--audio",
                   help="the audio transform of the new voice: none, or feature-space MLLR, "
                        "full (fmllr) or diagonal (fmllr-diag); default: none with --corpus, "
                        "fmllr-diag with --wav")
    p.set_defaults(func=_adapt)
    p = sub.add_parser("synthesize", help="FAP streams from a WAV with a trained model set "
                                          "(CSV, Parquet or MPEG-4 .fap)")
    p.add_argument("--models", required=True,
                   help="a trained model set (a pipeline's results/models)")
    p.add_argument("--wav", required=True, help="input speech, any rate >= 8 kHz")
    p.add_argument("--out", required=True,
                   help="output .csv / .parquet (frame, time in s, FAPs in FAPU) or .fap; "
                        "with --format rhubarb .tsv / .json, with --format arkit .csv")
    p.add_argument("--method", choices=[m.name for m in methods.REGISTRY.values()
                                        if m.blockwise],
                   help="synthesis variant (default: the pipeline's chosen one)")
    p.add_argument("--fps", type=int,
                   help="output frame rate (default 100 for CSV / Parquet, 25 for .fap)")
    _em_flags(p)
    p.add_argument("--block", type=int, default=2000,
                   help="frames per synthesis block (bounds memory on long inputs)")
    p.add_argument("--jobs", type=int, default=1,
                   help="threads synthesising blocks at once (default 1; the same output)")
    p.add_argument("--format", choices=tuple(FORMATS), default="faps",
                   help="faps: FAP streams (.csv / .parquet / .fap); rhubarb: Rhubarb Lip Sync "
                        "mouth cues in Rhubarb's layouts (.tsv / .txt / .json / .xml / .dat); "
                        "arkit: ARKit blendshape weights as a Live Link Face CSV take (--fps, "
                        "default 60)")
    p.add_argument("--extended-shapes", default="GHX",
                   help="Rhubarb's optional shapes to use, as its --extendedShapes (default "
                        "GHX, Rhubarb's; the others become their basic shape)")
    p.add_argument("--vtln", action="store_true",
                   help="normalise the input voice's vocal-tract length: warp the filter bank "
                        "by the factor (0.86-1.16) the audio models find most likely")
    p.set_defaults(func=_synthesize)
    p = sub.add_parser("rhubarb", add_help=False,
                       help="Rhubarb Lip Sync's command line (its flags, formats and "
                            "--machineReadable messages) answered by a model set (--models or "
                            "$AVMAP_MODELS); also installed as the command rhubarb")
    p = sub.add_parser("say", help="speak a text with espeak-ng into a WAV (any of its voices: "
                                   "en-us, de, fr, es, ...)")
    p.add_argument("--text", required=True)
    p.add_argument("--voice", default="en-us", help="espeak-ng voice (default en-us)")
    p.add_argument("--wpm", type=int, default=170, help="words per minute (default 170)")
    p.add_argument("--out", required=True, help="output .wav")
    p.set_defaults(func=_say)
    p = sub.add_parser("stream", help="synthesise FAPs from a WAV incrementally, as a live "
                                      "input would arrive, and report the per-chunk compute")
    p.add_argument("--models", required=True,
                   help="a trained model set (a pipeline's results/models)")
    p.add_argument("--wav", required=True)
    p.add_argument("--out", required=True, help="CSV / Parquet of frame, time (s), FAPs (FAPU)")
    p.add_argument("--method", choices=methods.STREAMABLE,
                   help="default: the model set's streamable method with the lowest "
                        "validation MSE (synthesis.json)")
    p.add_argument("--chunk-ms", type=float, default=10.0, help="audio per push (ms)")
    p.add_argument("--adapt-voice", action="store_true",
                   help="adapt to the voice while listening (a diagonal feature-space MLLR "
                        "transform, estimated anew every second; the output then differs from "
                        "avmap synthesize's)")
    _em_flags(p)
    p.set_defaults(func=_stream)
    p = sub.add_parser("serve", help="serve live lips: a WebSocket for audio streams "
                                     "(/ws) and a page that uses the microphone (/)")
    p.add_argument("--models", required=True,
                   help="a trained model set (a pipeline's results/models)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8765)
    p.add_argument("--method", choices=methods.STREAMABLE,
                   help="default: the model set's streamable method (synthesis.json)")
    p.add_argument("--allow-origin", action="append", default=[],
                   help="a web origin (e.g. https://example.org) whose pages may connect, "
                        "besides the server's own; repeatable")
    p.add_argument("--max-connections", type=int, default=64,
                   help="streams served at once by each worker (default 64)")
    p.add_argument("--workers", type=int, default=1,
                   help="processes sharing the port (default 1; one per core serves more "
                        "streams: see docs/live.md)")
    p.add_argument("--adapt-voice", action="store_true",
                   help="each stream adapts to its voice while listening (see avmap stream "
                        "--adapt-voice)")
    p.set_defaults(func=_serve)
    p = sub.add_parser("render", help="2D outer-lip animation (GIF / MP4) or frame strip (PNG) "
                                      "of FAP streams, optionally beside the ground truth")
    p.add_argument("--faps", required=True,
                   help="FAP streams: avmap synthesize / stream output (.csv, .parquet, .fap) "
                        "or a pipeline synthesis table with --utterance UTT:METHOD")
    p.add_argument("--utterance", help="utterance (and :method) within a pipeline table")
    p.add_argument("--truth", help="ground-truth FAPs to show beside them (same formats, or "
                                   "a pipeline frames table)")
    p.add_argument("--truth-utterance", help="utterance within --truth (default: --utterance)")
    p.add_argument("--wav", help="the audio, drawn as a waveform with a moving cursor")
    p.add_argument("--out", help="animation: .gif, or .mp4 (H.264 with the --wav sound in AAC)")
    p.add_argument("--strip", help="frame strip .png (like the paper's Fig. 3)")
    p.add_argument("--strip-frames", type=int, default=8, help="frames in the strip")
    p.add_argument("--fps", type=int, default=25, help="animation frame rate")
    p.add_argument("--start", type=float, default=0.0, help="start time (s)")
    p.add_argument("--end", type=float, help="end time (s; default: the end)")
    p.set_defaults(func=_render)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except (ValueError, OSError) as exc:
        print(f"avmap: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
