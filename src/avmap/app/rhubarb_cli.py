"""``rhubarb`` / ``avmap rhubarb``: Rhubarb Lip Sync's command line, answered by avmap.

Takes Rhubarb 1.14's flags (``-o``, ``-f tsv|json|xml|dat``, ``--extendedShapes``,
``--machineReadable``, ``-q``, ``--datFrameRate``, ``--datUsePrestonBlair``, ``--logFile``,
``--logLevel``, ``--consoleLevel``, ``--threads``, ``-d`` / ``--dialogFile``, ``-r`` /
``--recognizer``, ``--version``) and the input WAV, and writes what Rhubarb writes: the cues
on stdout or to ``-o`` in Rhubarb's layout (:func:`avmap.output.rhubarb.write_cues`), and on
stderr either short messages or, with ``--machineReadable``, Rhubarb's JSON lines (start,
progress, success / failure, log). Integrations that run the rhubarb executable (Rhubarb's
Blender add-on, its After Effects script, its Spine tool) run this one instead when pointed at
it. The mouth shapes come from a model set: ``--models DIR`` or the environment variable
``AVMAP_MODELS``. The dialog text and the recognizer are accepted and not used (avmap listens
to the audio; a note says so).
"""
from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import logging
import os
import sys
import time

from avmap.app import modelset, pipeline
from avmap.output import rhubarb

LEVELS = ("Trace", "Debug", "Info", "Warn", "Error", "Fatal")
RECOGNIZERS = ("pocketsphinx", "phonetic")
#: The environment variable naming the model set when ``--models`` is not given.
MODELS_ENV = "AVMAP_MODELS"


def _level(text: str) -> str:
    """A log level as Rhubarb names it, parsed without regard to case."""
    for name in LEVELS:
        if name.lower() == text.lower():
            return name
    raise argparse.ArgumentTypeError(f"{text} is not a valid Level value.")


def _choice(values):
    def parse(text: str) -> str:
        if text.lower() not in values:
            raise argparse.ArgumentTypeError(f"{text} is not one of {', '.join(values)}")
        return text.lower()
    return parse


class UsageError(ValueError):
    """An invalid command line (Rhubarb reports it as a failure and exits 1)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="rhubarb", description="Rhubarb Lip Sync's command line, answered by avmap: "
        "mouth cues for a WAV from an avmap model set (--models or $AVMAP_MODELS).")
    p.add_argument("inputFile", help="the input file, a sound file in WAVE format")
    p.add_argument("-o", "--output", help="the output file path (default: stdout)")
    p.add_argument("-f", "--exportFormat", type=_choice(rhubarb.FORMATS), default="tsv")
    p.add_argument("--extendedShapes", default="GHX", help="the extended shapes to use")
    p.add_argument("--machineReadable", action="store_true",
                   help="all output to stderr as JSON lines, as Rhubarb's")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="only warnings and errors on stderr")
    p.add_argument("--datFrameRate", type=float, default=24.0)
    p.add_argument("--datUsePrestonBlair", action="store_true")
    p.add_argument("-d", "--dialogFile", help="accepted, not used (avmap listens to the audio)")
    p.add_argument("-r", "--recognizer", type=_choice(RECOGNIZERS), default="pocketsphinx",
                   help="accepted, not used: the model set's shape classifier recognises")
    p.add_argument("--threads", type=int, default=1, help="synthesis threads")
    p.add_argument("--logFile", help="a log file ([Level] message lines, as Rhubarb's)")
    p.add_argument("--logLevel", type=_level, default="Debug")
    p.add_argument("--consoleLevel", type=_level, default="Error")
    p.add_argument("--models", help=f"the avmap model set (default: ${MODELS_ENV})")
    p.add_argument("--version", action=_Version, nargs=0,
                   help="print the version, as Rhubarb prints it, and exit")
    return p


class _Version(argparse.Action):
    """Rhubarb's ``--version`` output (which its After Effects script parses), verbatim."""

    def __call__(self, parser, namespace, values, option_string=None):
        sys.stdout.write(f"\nRhubarb Lip Sync version {rhubarb.RHUBARB_VERSION}-avmap\n\n")
        parser.exit()


class _Log:
    """Rhubarb's stderr sinks (nice, quiet or machine-readable) and its log file."""

    def __init__(self, args):
        self.args = args
        self.machine = args.machineReadable and not args.quiet
        self.file = open(args.logFile, "w") if args.logFile else None   # afresh, as Rhubarb
        self.percent = 0

    @contextlib.contextmanager
    def routing(self):
        """Log records of avmap's modules (a front end's repair warnings ...) through this
        sink while in the block: JSON lines with --machineReadable, the log file's layout;
        warnings and above shown whatever the console level (nothing repaired unsaid)."""
        sink = self

        class Handler(logging.Handler):
            def emit(self, record):
                level = {logging.DEBUG: "Debug", logging.INFO: "Info",
                         logging.WARNING: "Warn", logging.ERROR: "Error"}.get(
                    record.levelno, "Fatal" if record.levelno > logging.ERROR else "Trace")
                sink.log(level, record.getMessage(), force=record.levelno >= logging.WARNING)

        logger = logging.getLogger("avmap")
        handler, propagate, level = Handler(), logger.propagate, logger.level
        logger.addHandler(handler)
        logger.propagate = False
        logger.setLevel(logging.DEBUG)
        try:
            yield
        finally:
            logger.removeHandler(handler)
            logger.propagate, logger.level = propagate, level

    def _emit(self, line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    def _to_file(self, level: str, message: str) -> None:
        """The entry in the log file, at or above --logLevel (Rhubarb's file layout)."""
        if self.file and LEVELS.index(level) >= LEVELS.index(self.args.logLevel):
            stamp = datetime.datetime.now().strftime("%Y-%m-%d %H:%M:%S")
            self.file.write(f"[{stamp}] 0 [{level}] {message}\n")
            self.file.flush()

    def log(self, level: str, message: str, force: bool = False) -> None:
        self._to_file(level, message)
        shown = force or LEVELS.index(level) >= LEVELS.index(self.args.consoleLevel)
        if not shown or (self.args.quiet and LEVELS.index(level) < LEVELS.index("Warn")):
            return
        if self.machine:
            self._emit(json.dumps({"type": "log", "log": {"level": level, "message": message}}))
        else:
            self._emit(f"[{level}] {message}")

    def _semantic(self, entry: dict, level: str, message: str) -> None:
        self._to_file(level, message)                 # the console gets the entry below
        if self.machine:
            entry["log"] = {"level": level, "message": message}
            self._emit(json.dumps(entry))

    def start(self, path: str) -> None:
        self._semantic({"type": "start", "file": path}, "Info",
                       f"Application startup. Input file: {path}.")
        if not self.machine and not self.args.quiet:
            self._emit(f"Generating lip sync data for {path}.")

    def progress(self, value: float) -> None:
        percent = int(value * 100)
        if percent <= self.percent:
            return
        self.percent = percent
        self._semantic({"type": "progress", "value": round(value, 2)}, "Trace",
                       f"Progress: {percent}%")

    def success(self) -> None:
        self._semantic({"type": "success"}, "Info", "Application terminating normally.")
        if not self.machine and not self.args.quiet:
            self._emit("Done.")

    def failure(self, reason: str) -> None:
        self._semantic({"type": "failure", "reason": reason}, "Fatal",
                       f"Application terminating with error: {reason}")
        if not self.machine:
            self._emit(f"Error: {reason}")


def cues_for_wav(ms: modelset.ModelSet, wav, extended: str, jobs: int = 1,
                 progress=lambda value: None, warn=lambda line: None) -> list:
    """Rhubarb cues of the WAV ``wav`` from the model set ``ms``
    (:func:`avmap.app.pipeline.mouth_shapes`: its shape classifier on the audio, or, without
    one, the FAP prototype rule on its default method's FAPs), the audio read, analysed and
    shaped a block at a time. ``warn`` gets the voice guard's line when the voice is unlike
    every training voice; ``progress(value)`` rises from 0 to 0.9 as the file is read (as
    the work advances: it is read as the shapes need it)."""
    with pipeline.Listening(ms, wav, progress=lambda share: progress(0.9 * share)) as heard:
        labels = pipeline.mouth_shapes(ms, heard, jobs, warn)
    line = heard.voice_warning()
    if line:
        warn(f"{wav}: {line}")
    return rhubarb.cues_from_frames(labels, heard.duration_s, extended)


def main(argv=None) -> int:
    """Run Rhubarb's command line ``argv`` (default: sys.argv[1:]); 0 on success, 1 on an
    error (said as Rhubarb says it)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args, extra = parser().parse_known_args(argv)
        error = f"unrecognised arguments: {' '.join(extra)}" if extra else None
    except UsageError as exc:
        args = argparse.Namespace(inputFile=None, machineReadable="--machineReadable" in argv,
                                  quiet=False, logFile=None, logLevel="Debug",
                                  consoleLevel="Error")
        error = str(exc)
    log = _Log(args)
    try:
        with log.routing():
            return _run(args, log, error)
    finally:
        if log.file:
            log.file.close()


def _run(args, log: _Log, usage_error: str | None) -> int:
    """main's work once the command line is read (``usage_error``: what is wrong with it)."""
    t0 = time.perf_counter()
    if usage_error:
        log.failure(f"Invalid command line: {usage_error}")
        return 1
    log.start(args.inputFile)
    try:
        if args.threads < 1:
            raise ValueError("Thread count must be 1 or higher.")
        args.extendedShapes = rhubarb.extended_shapes(args.extendedShapes)
        if args.dialogFile:
            if not os.path.isfile(args.dialogFile):
                raise ValueError(f"{args.dialogFile}: dialog file not found")
            log.log("Warn", f"avmap listens to the audio and does not use dialog text: "
                            f"{args.dialogFile} ignored", force=True)
        models = args.models or os.environ.get(MODELS_ENV)
        if not models:
            raise ValueError(f"no model set: pass --models DIR or set {MODELS_ENV} to a "
                             "trained model set (a pipeline's results/models)")
        ms = modelset.open_model_set(models)
        source = "shape classifier" if ms.mouth_shapes is not None else \
            f"FAP prototypes of {ms.default_method}"
        log.log("Info", f"Starting animation ({source} of {models}).")
        cues = cues_for_wav(ms, args.inputFile, args.extendedShapes, args.threads,
                            log.progress, lambda line: log.log("Warn", line, force=True))
        log.log("Info", "Starting export.")
        text = rhubarb.write_cues(None, cues, args.exportFormat, args.inputFile,
                                  args.extendedShapes, args.datFrameRate,
                                  args.datUsePrestonBlair)
        if args.output:
            with open(args.output, "w") as h:
                h.write(text)
        else:
            sys.stdout.write(text)
            sys.stdout.flush()
        log.progress(1.0)
        log.log("Info", f"Done exporting ({len(cues)} cues in "
                        f"{time.perf_counter() - t0:.1f} s).")
        log.success()
        return 0
    except (ValueError, OSError) as exc:
        log.failure(f"Error processing file {args.inputFile}. {exc}")
        return 1


if __name__ == "__main__":
    sys.exit(main())
