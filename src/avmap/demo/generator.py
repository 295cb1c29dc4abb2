"""The demo corpus generator: espeak-ng speech with coarticulated lip markers in C3D.

Mirrors the paper's recording set-up: S phoneme-balanced sentences x R repetitions (reps 1..R-1
train, rep R validation) plus M other sentences for test; audio as 16-bit mono WAV; 50 markers
at MPEG-4 FDPs captured at 75 Hz with rigid head motion, measurement noise, dropouts and spikes.
Several speakers (:mod:`avmap.demo.speakers`): the takes of the S sentences go round the
training speakers (take r of sentence s: training speaker (s + r) mod n), every training speaker
reads every test sentence (test: within speaker), and every new speaker reads them too (the
``new_speaker`` split) and the first ``adaptation_takes`` training sentences once (the
``adaptation`` split: a few takes of a new face to adapt a model set to,
:mod:`avmap.app.adaptation`).
Beside every C3D the generator writes the noise-free truth (``truth/{utterance}.npz`` and
``.json``) for tests, and ``manifest.csv``, the corpus contract (:mod:`avmap.corpus`) that users'
corpora follow too.
"""
from __future__ import annotations

import io
import json
import logging
import multiprocessing
import warnings
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import c3d
import numpy as np
from scipy.io import wavfile
from scipy.spatial.transform import Rotation

from avmap import settings
from avmap.corpus import SAFE_ID, Utterance, write_manifest
from avmap.demo import realism, speakers as speakers_mod, tts as tts_mod
from avmap.face import articulation, markers
from avmap.frontend import fap, features, voice as voice_mod
from avmap.frontend.phones import arpabet_of_espeak, write_phones

log = logging.getLogger(__name__)

_WORDS = {
    "det": "the a this that my your his her our their every one some no".split(),
    "adj": ("big small red blue green old new warm cold quiet loud happy sad bright dark "
            "smooth rough heavy light quick slow young proud calm tired clever gentle brave "
            "pale deep round sharp shiny wooden purple yellow").split(),
    "noun": ("boy girl man woman dog cat horse bird fish tree house car boat train ship "
             "book pen chair table window door garden river mountain village city road "
             "bridge apple orange banana bread cheese milk water coffee tea teacher doctor "
             "farmer baby mother father brother sister friend king queen shoe hat coat "
             "voice music picture letter phone box ball cup spoon moon sun star cloud "
             "rain snow wind fire stone paper money job plan idea story").split(),
    "verb": ("sees takes brings finds wants loves hates moves pushes pulls opens closes "
             "watches follows helps builds breaks paints reads writes buys sells throws "
             "catches carries keeps leaves meets joins wakes").split(),
    "prep": "near behind under over beside into from with without through across".split(),
    "adv": "quickly slowly gently happily quietly often always never soon today".split(),
}
_TEMPLATES = (
    "det adj noun verb det noun prep det noun",
    "det noun verb det adj noun adv",
    "det adj noun adv verb det noun prep det adj noun",
    "det noun prep det noun verb det adj noun",
    "adv det adj noun verb det noun",
)


@dataclass
class DemoConfig:
    """The ``corpus.demo`` section of config.yaml: settings of the demo corpus generator."""

    seed: int = 1
    sentences: int = 12
    repetitions: int = 5
    test_sentences: int = 9
    adaptation_takes: int = 10    # training sentences each new speaker reads once (adaptation)
    mocap_rate: float = 75.0
    audio_rate: int = 44100
    marker_set: str = "full"
    labels: dict = field(default_factory=dict)   # FDP -> label written in the C3D files
    voice: str = "en-us"
    lead_in_s: float = 0.5
    lead_out_s: float = 0.5
    noise_mm: float = 0.03
    head_rotation_deg: float = 2.0
    head_translation_mm: float = 3.0
    gaps_per_file: int = 4
    long_gap_fraction: float = 0.25
    long_gap_s: tuple = (0.3, 0.6)
    spikes_per_file: int = 3
    spike_mm: tuple = (8.0, 20.0)
    candidate_pool: int = 10
    realism: str = "realistic"    # realistic (the mechanisms below) or clean (none of them)
    styles: bool = True
    take_variation: bool = True
    independent_articulators: bool = True
    anticipation: bool = True
    posture: bool = True
    loose_coupling: bool = True
    speakers: list = field(default_factory=lambda: [dict(d) for d in
                                                    speakers_mod.DEFAULT_SPEAKERS])

    #: The smallest value of each count and rate (the config schema's ``minimum``; the
    #: marker rate: above 20 Hz), checked before anything is written.
    MINIMA = {"sentences": 1, "repetitions": 2, "test_sentences": 0, "adaptation_takes": 0,
              "audio_rate": 8000}
    MOCAP_RATE_ABOVE = 20.0

    @classmethod
    def from_dict(cls, d: dict | None) -> "DemoConfig":
        cfg = settings.from_mapping(cls, d, "corpus.demo")
        for key, least in cls.MINIMA.items():
            if getattr(cfg, key) < least:
                raise ValueError(f"corpus.demo.{key}: {getattr(cfg, key)} is less than the "
                                 f"minimum of {least}")
        if not cfg.mocap_rate > cls.MOCAP_RATE_ABOVE:
            raise ValueError(f"corpus.demo.mocap_rate: {cfg.mocap_rate} Hz must be above "
                             f"{cls.MOCAP_RATE_ABOVE:g}")
        cfg.realism_switches()              # a clear error for an unknown realism level
        cfg.speaker_list()                  # and for a bad speaker
        return cfg

    def speaker_list(self) -> list[speakers_mod.Speaker]:
        """The speakers whose voices are installed (:meth:`speakers_left_out` names the
        others), checked: unique safe names, at least one of role train."""
        out = [s for s in self._configured() if tts_mod.missing(s.voice) is None]
        if not any(s.role == "train" for s in out):
            raise ValueError("corpus.demo.speakers: no speaker of role train"
                             + "".join(f"; {n} left out: {why}"
                                       for n, why in self.speakers_left_out().items()))
        return out

    def speakers_left_out(self) -> dict[str, str]:
        """{name: why} of the configured speakers whose voice is not installed here (a
        Festival voice without Festival): the corpus is made of the others."""
        return {s.name: why for s in self._configured() if (why := tts_mod.missing(s.voice))}

    def _configured(self) -> list[speakers_mod.Speaker]:
        out = [s if isinstance(s, speakers_mod.Speaker) else speakers_mod.Speaker.from_dict(s)
               for s in self.speakers]
        names = [s.name for s in out]
        bad = [n for n in names if not SAFE_ID.fullmatch(str(n))]
        if bad or len(set(names)) < len(names):
            raise ValueError(f"corpus.demo.speakers: names must be unique safe ids, got {names}")
        return out

    def realism_switches(self) -> realism.Realism:
        """The realism mechanisms in force (:mod:`avmap.demo.realism`)."""
        return realism.Realism.from_settings(
            self.realism, {m: getattr(self, m) for m in realism.MECHANISMS})


@dataclass(frozen=True)
class Take:
    """One take of the corpus plan: id, sentence number, repetition, split, speaker name and
    index of its text among the selected sentences."""

    utterance: str
    sentence: int
    repetition: int
    split: str
    speaker: str
    text: int


def plan(cfg: DemoConfig) -> list[Take]:
    """Every take of a demo corpus, known before it is generated (for the workflow's DAG)."""
    sp = cfg.speaker_list()
    train = [s.name for s in sp if s.role == "train"]
    takes = []
    for s in range(1, cfg.sentences + 1):
        for r in range(1, cfg.repetitions + 1):
            split = "validation" if r == cfg.repetitions else "train"
            takes.append(Take(f"s{s:03d}_r{r}", s, r, split, train[(s + r) % len(train)],
                              s - 1))
    for m in range(1, cfg.test_sentences + 1):
        for speaker in sp:
            takes.append(Take(f"t{m:03d}_{speaker.name}", cfg.sentences + m, 1,
                              "test" if speaker.role == "train" else "new_speaker",
                              speaker.name, cfg.sentences + m - 1))
    return takes + adaptation_plan(cfg)


def adaptation_plan(cfg: DemoConfig) -> list[Take]:
    """The adaptation takes: each new speaker reads the first ``adaptation_takes`` training
    sentences once (all of them when there are fewer), planned after every other take so
    that they change none of them."""
    if cfg.adaptation_takes < 0:
        raise ValueError(f"corpus.demo.adaptation_takes {cfg.adaptation_takes} must be >= 0")
    return [Take(f"a{s:03d}_{sp.name}", s, 1, "adaptation", sp.name, s - 1)
            for sp in cfg.speaker_list() if sp.role == "new"
            for s in range(1, min(cfg.adaptation_takes, cfg.sentences) + 1)]


def utterance_ids(cfg: DemoConfig) -> list[str]:
    """Utterance ids of a demo corpus, known before it is generated (for the workflow's DAG)."""
    return [t.utterance for t in plan(cfg)]


def markers_for(marker_set: str) -> list[str]:
    """FDP names of a marker set: "full" (50 markers) or "reduced" (8.1-8.4 only)."""
    if marker_set == "full":
        return markers.marker_names()
    if marker_set == "reduced":
        return ["8.1", "8.2", "8.3", "8.4"]
    raise ValueError(f"unknown marker_set {marker_set!r} (full or reduced)")


# ---------------------------------------------------------------- sentences

def _diphones(phones: list[str]) -> set[str]:
    return {f"{a}-{b}" for a, b in zip(phones, phones[1:])}


def candidate_sentences(n: int, rng: np.random.Generator) -> list[str]:
    """``n`` distinct random sentences from the word list and templates."""
    pool, seen = [], set()
    while len(pool) < n:
        words = [rng.choice(_WORDS[slot]) for slot in rng.choice(_TEMPLATES).split()]
        text = " ".join(words).capitalize() + "."
        if text not in seen:
            seen.add(text)
            pool.append(text)
    return pool


def select_sentences(pool: list[str], phones: list[list[str]], n: int) -> list[str]:
    """``n`` sentences of ``pool`` chosen greedily for phoneme and diphone coverage.

    phones: the phoneme list of each pool sentence. Each pick maximises the number of
    phonemes (weight 4) and diphones (weight 1) not yet covered.
    """
    units = [(set(p), _diphones(p)) for p in phones]
    chosen, have_p, have_d = [], set(), set()
    remaining = list(range(len(pool)))
    for _ in range(n):
        gains = [4 * len(units[i][0] - have_p) + len(units[i][1] - have_d) for i in remaining]
        best = remaining.pop(int(np.argmax(gains)))
        chosen.append(pool[best])
        have_p |= units[best][0]
        have_d |= units[best][1]
    return chosen


# ---------------------------------------------------------------- one utterance

def _head_motion(times: np.ndarray, rng: np.random.Generator, deg: float, mm: float):
    """Slow rigid head motion: rotations (T,) scipy Rotation and translations (T, 3) in mm."""
    def slow(amp):
        f = rng.uniform(0.1, 0.6, size=2)
        ph = rng.uniform(0, 2 * np.pi, size=2)
        w = rng.uniform(0.4, 1.0, size=2)
        s = sum(wi * np.sin(2 * np.pi * fi * times + pi) for wi, fi, pi in zip(w, f, ph))
        return amp * (s - s[0]) / w.sum()  # the recording starts upright, at rest
    angles = np.stack([slow(deg) for _ in range(3)], axis=1)
    trans = np.stack([slow(mm) for _ in range(3)], axis=1)
    return Rotation.from_euler("xyz", angles, degrees=True), trans


#: Lab frame of the (simulated) capture volume: lab = LAB_ROTATION @ face + LAB_OFFSET. The
#: subject faces the lab's -x axis, lab z is up, as in many Vicon set-ups.
LAB_ROTATION = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
LAB_OFFSET = np.array([1200.0, 350.0, 1500.0])
_HEAD_PIVOT = np.array([0.0, -110.0, -40.0])


def _disjoint_runs(n_frames: int, weights: np.ndarray, lengths: list[int], rng,
                   taken: np.ndarray, start_min: int = 0,
                   margin: int = 4) -> list[tuple[int, int, int]]:
    """Place runs (marker, start, length) that do not touch each other on the same marker.

    weights: probability of each marker to be hit, shape (M,).
    """
    runs = []
    for length in lengths:
        for _ in range(1000):
            m = int(rng.choice(len(weights), p=weights))
            s = int(rng.integers(start_min, max(start_min + 1, n_frames - length - margin)))
            lo, hi = max(0, s - margin), min(n_frames, s + length + margin)
            if s + length < n_frames - 1 and not taken[lo:hi, m].any():
                taken[lo:hi, m] = True
                runs.append((m, s, length))
                break
        else:
            raise RuntimeError("could not place a marker dropout; the file is too short")
    return runs


def _artefacts(cfg: DemoConfig, n_frames: int, names: list[str], long_gap: bool, rng):
    """Gaps (marker, start, length) and spikes (marker, start, length, offset xyz) of a file.

    Half of them hit the outer-lip markers, which occlude most in real face capture.
    """
    n_markers = len(names)
    taken = np.zeros((n_frames, n_markers), bool)
    lip = np.isin(names, markers.OUTER_LIP)
    weights = np.where(lip, 0.5 / max(1, lip.sum()), 0.5 / max(1, (~lip).sum()))
    weights /= weights.sum()
    fs = cfg.mocap_rate
    gap_len = [int(np.clip(2 + rng.geometric(1 / 5.0), 2, int(0.12 * fs) + 2))
               for _ in range(cfg.gaps_per_file)]
    gaps = []
    if long_gap:
        length = int(rng.uniform(*cfg.long_gap_s) * fs)
        gaps += _disjoint_runs(n_frames, weights, [length], rng, taken,
                               start_min=int((cfg.lead_in_s + 0.2) * fs))
    gaps += _disjoint_runs(n_frames, weights, gap_len, rng, taken, start_min=1)
    spikes = []
    spike_len = [int(rng.integers(1, 3)) for _ in range(cfg.spikes_per_file)]
    for m, s, length in _disjoint_runs(n_frames, weights, spike_len, rng, taken, start_min=1):
        direction = rng.normal(size=3)
        offset = direction / np.linalg.norm(direction) * rng.uniform(*cfg.spike_mm)
        spikes.append((m, s, length, offset))
    return gaps, spikes


def synthesize_take(text: str, cfg: DemoConfig, rng: np.random.Generator, long_gap: bool,
                    style: str = "neutral", realism_rng: np.random.Generator | None = None,
                    speaker: speakers_mod.Speaker | None = None,
                    face_of: speakers_mod.Speaker | None = None) -> dict:
    """Audio, lab-frame marker tracks with artefacts, and the truth of one take.

    rng drives what the clean corpus has (speech settings, noise, head motion, artefacts);
    realism_rng the realism mechanisms (:mod:`avmap.demo.realism`), so that the clean corpus does
    not change when they are switched off; speaker: who speaks (:mod:`avmap.demo.speakers`; its
    voice and face), the first configured speaker by default; face_of: whose face moves (its
    lip style, :func:`speakers.lip_style <avmap.demo.speakers.lip_style>`), the speaker's own
    by default: the same take with another speaker's face has the same audio, phoneme times
    and take-level motion, only the face's own way of articulating differs
    (:func:`face_swapped_faps`). Returns a dict with: audio
    (int16, (N,)), points (F, M, 3) mm lab frame, valid (F, M) bool, names (M FDP names),
    phonemes, truth arrays and the artefact lists.
    """
    r = cfg.realism_switches()
    rr = realism_rng if realism_rng is not None else np.random.default_rng(0)
    sp = speaker or cfg.speaker_list()[0]
    ls = speakers_mod.lip_style(face_of or sp, cfg.seed)
    st = realism.STYLES[style]
    wpm, pitch, pitch_range = rng.uniform(150, 190), rng.uniform(38, 62), rng.uniform(35, 65)
    wpm, pitch = wpm * sp.rate, pitch - 50 + sp.pitch
    festival = sp.voice.startswith(tts_mod.FESTIVAL)
    variant = sp.variant or (st.variant if r.styles and not festival else "")
    tts = tts_mod.engine(sp.voice, variant)
    if r.styles:
        wpm, pitch, pitch_range = wpm * st.rate, pitch - 50 + st.pitch, pitch_range - 50 + st.pitch_range
    markup = realism.speech_markup(text, rr) if r.take_variation else None
    markup = markup if tts.takes_markup else None
    speech = tts.synthesize(markup or text, words_per_minute=int(wpm),
                            pitch=int(np.clip(pitch, 0, 100)),
                            pitch_range=int(np.clip(pitch_range, 0, 100)), ssml=bool(markup))
    sr = cfg.audio_rate
    # the speaker's vocal tract: frequencies x vtl, durations (and phoneme times) / vtl
    audio = voice_mod.warp_vocal_tract(speech.audio.astype(float), speech.rate, sr, sp.vtl)
    speech_end = len(audio) / sr
    phonemes = [(p, t * speech_end * speech.rate / len(speech.audio))
                for p, t in speech.phonemes]
    audio = voice_mod.tilt(audio, sr, sp.tilt_db)
    lead_in_s, lead_out_s = realism.silences(r, rr, cfg.lead_in_s, cfg.lead_out_s, wpm / 170.0)
    lead = int(lead_in_s * sr)
    audio = np.concatenate([np.zeros(lead), audio, np.zeros(int(lead_out_s * sr))])
    room_rng = np.random.default_rng([cfg.seed, 0xA0D10, sp.seed])
    audio = voice_mod.reverberate(audio, sr, sp.rt60_s, room_rng)
    gain = rng.uniform(0.6, 0.9) * 32767 / max(np.abs(audio).max(), 1.0)
    audio = audio * gain + rng.normal(scale=rng.uniform(3.0, 12.0), size=len(audio))
    audio = voice_mod.add_noise(audio, sr, sp.snr_db, room_rng)
    audio = np.clip(np.rint(audio), -32768, 32767).astype(np.int16)
    total = len(audio) / sr

    segments = articulation.segments_from_events(phonemes, speech_end, lead_in_s, total)
    # the clean corpus's lead and gains, drawn in every mode so that rng's stream (noise, head
    # motion, artefacts) is the same whatever the realism mechanisms do
    lead_s = float(np.clip(rng.normal(0.04, 0.008), 0.02, 0.06))
    scale5 = np.clip(rng.normal(1.0, 0.07, size=5), 0.8, 1.2)  # jaw, aperture, spread, prot, corner
    scale = scale5[[1, 0, 0, 2, 2, 4, 4, 3]] * ls.gains
    if any(getattr(r, m) for m in realism.MECHANISMS):
        leads, gains = realism.gesture_timing_and_gains(segments, r, st, rr)
        leads, gains = leads * (ls.lead if r.anticipation else 1.0), gains * scale
        motion = realism.Motion(r, segments, st, rr)
        rest = realism.rest_posture(r, rr) + (ls.rest if r.posture else 0.0)
    else:   # lips closed and relaxed at rest: the neutral face
        leads = np.array([0.0 if seg.silence else lead_s for seg in segments])
        gains, motion, rest = scale, None, None

    def tracks(times):
        p = articulation.lip_parameters(segments, times, leads, gains,
                                        r.independent_articulators, rest,
                                        realism.GESTURE_SPEED if r.independent_articulators
                                        else 1.0,
                                        ls.offsets if r.independent_articulators else None)
        return p if motion is None else p + motion(times)

    neutral = markers.scaled_neutral(ls.size, ls.mouth_width)
    fs = cfg.mocap_rate
    n_frames = int(round(total * fs))
    t_mocap = np.arange(n_frames) / fs
    names = markers_for(cfg.marker_set)
    clean_face = markers.marker_positions(names, tracks(t_mocap), neutral)

    moving_head = cfg.marker_set == "full"
    if moving_head:
        rot, trans = _head_motion(t_mocap, rng, cfg.head_rotation_deg, cfg.head_translation_mm)
        rel = clean_face - _HEAD_PIVOT
        head = np.stack([rot[i].apply(rel[i]) for i in range(n_frames)]) + _HEAD_PIVOT
        head += trans[:, None, :]
    else:
        head = clean_face
    points = head @ LAB_ROTATION.T + LAB_OFFSET
    points = points + rng.normal(scale=cfg.noise_mm, size=points.shape)

    gaps, spikes = _artefacts(cfg, n_frames, names, long_gap, rng)
    valid = np.ones((n_frames, len(names)), bool)
    for m, s, length in gaps:
        valid[s:s + length, m] = False
    for m, s, length, offset in spikes:
        points[s:s + length, m] += offset

    # Truth at the pipeline's 100 fps frame times.
    n100 = features.frame_count(len(audio), sr)
    t100 = features.frame_times(n100)
    params100 = tracks(t100)
    full = markers.marker_names()
    neutral_mm = {n: np.asarray(p) for n, p in neutral.items()}
    pos100 = markers.marker_positions(full, params100, neutral)
    truth_faps = fap.faps_from_positions({n: pos100[:, i] for i, n in enumerate(full)},
                                         neutral_mm, fap.fapu(neutral_mm))
    allowed = {f.column for f in fap.available_faps(names)}
    return {
        "audio": audio, "rate": sr, "points": points, "valid": valid, "names": names,
        "phonemes": [(p, t + lead_in_s) for p, t in phonemes], "speaker": sp.name,
        "times": t100, "params": params100,
        "leads": np.asarray(leads, float).tolist(),
        "style": style, "speech_start": lead_in_s,
        "faps": {k: v for k, v in truth_faps.items() if k in allowed},
        "gaps": gaps, "spikes": spikes,
    }


# ---------------------------------------------------------------- files

def write_c3d(path: Path, labels: list[str], points: np.ndarray, valid: np.ndarray,
              rate: float) -> None:
    """Write marker tracks (F, M, 3) mm with a validity mask (F, M) as a float C3D file.

    Missing samples get residual -1 (the C3D convention); valid ones residual 1.
    """
    writer = c3d.Writer(point_rate=float(rate), analog_rate=0.0)
    writer.set_point_labels(labels)
    empty = np.zeros((0, 0), np.float32)
    frames = []
    for f in range(points.shape[0]):
        block = np.zeros((points.shape[1], 5), np.float32)
        block[:, :3] = points[f]
        block[:, 3] = np.where(valid[f], 1.0, -1.0)
        frames.append((block, empty))
    writer.add_frames(frames)
    with open(path, "wb") as h, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "No analog data found in file."
        writer.write(h)


def write_wav(path: Path, audio: np.ndarray, rate: int) -> None:
    """Write int16 samples as a mono 16-bit PCM WAV file."""
    wavfile.write(path, int(rate), np.asarray(audio, np.int16))


def _isolated(fn, tasks, processes: int):
    """Run ``fn`` over ``tasks``, each in a freshly forked worker process.

    espeak-ng keeps state between syntheses (the same text comes out a few samples different
    on a second call), so each task starts from a process that never synthesised anything:
    the parent never calls espeak-ng itself. This also spreads the work over the cores.
    """
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(processes, maxtasksperchild=1) as pool:
        return pool.map(fn, tasks, chunksize=1)


def _phoneme_lists(args):
    voice, texts = args
    tts = tts_mod.Espeak(voice)
    return [tts.phonemes(t) for t in texts]


def _make_utterance(task):
    """Generate and write one utterance (runs in a fresh worker); returns its manifest row."""
    out, cfg, i, take, text, long_gap, style = task
    names = markers_for(cfg.marker_set)
    speaker = {s.name: s for s in cfg.speaker_list()}[take.speaker]
    u = synthesize_take(text, cfg, np.random.default_rng([cfg.seed, i]), long_gap, style,
                        np.random.default_rng([cfg.seed, i, 1]), speaker)
    utt = take.utterance
    write_c3d(out / "c3d" / f"{utt}.c3d", [cfg.labels.get(n, n) for n in names], u["points"],
              u["valid"], cfg.mocap_rate)
    write_wav(out / "wav" / f"{utt}.wav", u["audio"], u["rate"])
    _write_npz(out / "truth" / f"{utt}.npz", times=u["times"], params=u["params"], **u["faps"])
    meta = {"utterance": utt, "speaker": u["speaker"], "style": u["style"],
            "speech_start_s": u["speech_start"],
            "leads_s": u["leads"], "phonemes": u["phonemes"],
            "gaps": [{"marker": names[m], "start": s, "length": n} for m, s, n in u["gaps"]],
            "spikes": [{"marker": names[m], "start": s, "length": n,
                        "offset_mm": [round(float(v), 4) for v in off]}
                       for m, s, n, off in u["spikes"]]}
    (out / "truth" / f"{utt}.json").write_text(json.dumps(meta, indent=1))
    write_phones(out / "phones" / f"{utt}.tsv", phone_alignment(u["phonemes"]))
    return Utterance(utt, str(take.sentence), take.repetition, take.split, f"c3d/{utt}.c3d",
                     f"wav/{utt}.wav", text, speaker=take.speaker, phones=f"phones/{utt}.tsv")


def phone_alignment(phonemes: list[tuple[str, float]]) -> list[tuple[float, float, str]]:
    """espeak-ng's phoneme events [(name, start s)] as a phone alignment [(start, end,
    ARPAbet phone)] (:mod:`avmap.frontend.phones`): each phoneme lasts until the next event;
    the last event (espeak's closing pause) ends the speech."""
    return [(float(t), float(phonemes[k + 1][1]), arpabet_of_espeak(p))
            for k, (p, t) in enumerate(phonemes[:-1]) if phonemes[k + 1][1] > t]


def _write_npz(path: Path, **arrays) -> None:
    """Like numpy.savez, with fixed zip timestamps so that the bytes are reproducible."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        for name, arr in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(arr), allow_pickle=False)
            z.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)),
                       buf.getvalue())


def _tasks(out: Path, cfg: DemoConfig) -> list[tuple]:
    """The generation task of every take of the plan: (out, cfg, index, take, text, long gap,
    style), the index seeding the take's random streams."""
    rng = np.random.default_rng(cfg.seed)
    n_texts = cfg.sentences + cfg.test_sentences
    pool = candidate_sentences(cfg.candidate_pool * n_texts, rng)
    phones = _isolated(_phoneme_lists, [(cfg.voice, pool)], 1)[0]
    texts = select_sentences(pool, phones, n_texts)
    takes = plan(cfg)
    extra = adaptation_plan(cfg)
    main = takes[:len(takes) - len(extra)]
    # long gaps and styles of the adaptation takes from streams of their own (the others'
    # stay those of a corpus without adaptation takes)
    long_files = set()
    styles = []
    for group, gap_rng, style_seed in ((main, rng, 2),
                                       (extra, np.random.default_rng([cfg.seed, 3]), 4)):
        n_long = int(round(cfg.long_gap_fraction * len(group)))
        long_files |= {len(styles) + k for k in
                       gap_rng.choice(len(group), size=n_long, replace=False).tolist()}
        styles += realism.assign_styles([(t.sentence, t.repetition, t.split) for t in group],
                                        np.random.default_rng([cfg.seed, style_seed]),
                                        cfg.realism_switches().styles)
    return [(out, cfg, i, take, texts[take.text], i in long_files, style)
            for i, (take, style) in enumerate(zip(takes, styles))]


def _face_faps(task):
    """The truth FAPs of one take with the face of another speaker (runs in a fresh worker)."""
    out, cfg, i, take, text, long_gap, style, face_name = task
    sp = {s.name: s for s in cfg.speaker_list()}
    u = synthesize_take(text, cfg, np.random.default_rng([cfg.seed, i]), long_gap, style,
                        np.random.default_rng([cfg.seed, i, 1]), sp[take.speaker],
                        sp[face_name])
    return u["faps"]


def face_swapped_faps(cfg: DemoConfig, utterances: list[str], face_name: str,
                      processes: int = 2) -> dict[str, dict[str, np.ndarray]]:
    """The noise-free truth FAPs {utterance: {fap column: (T,) FAPU of that face}} at 100 fps
    of demo takes as the face of speaker ``face_name`` would articulate them: the same audio,
    phoneme times and take-level motion as the corpus's take, another face's lip style.

    What a model that hears a new voice perfectly can at best give: the motion of the faces it
    was trained on. With ``face_name`` the take's own speaker it is the take's truth
    (``truth/{utterance}.npz``).
    """
    by_id = {t[3].utterance: t for t in _tasks(Path("."), cfg)}
    missing = [u for u in utterances if u not in by_id]
    if missing:
        raise ValueError(f"not takes of this demo corpus: {missing[:5]}")
    tasks = [by_id[u] + (face_name,) for u in utterances]
    return dict(zip(utterances, _isolated(_face_faps, tasks, processes)))


def generate(out_dir: str | Path, cfg: DemoConfig, processes: int = 2) -> Path:
    """Generate the demo corpus in ``out_dir``; returns the manifest path.

    Layout: ``c3d/{utt}.c3d``, ``wav/{utt}.wav``, ``truth/{utt}.npz`` + ``.json``,
    ``phones/{utt}.tsv`` (the phone alignment, :func:`phone_alignment`), ``manifest.csv`` and ``corpus.json`` (the settings and each speaker's FAPU).
    Deterministic: the same settings give the same bytes, whatever ran before in the process.
    """
    out = Path(out_dir)
    for sub in ("c3d", "wav", "truth", "phones"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    left_out = cfg.speakers_left_out()
    for name, why in left_out.items():
        log.warning("demo corpus: speaker %s left out: %s", name, why)
    rows = _isolated(_make_utterance, _tasks(out, cfg), processes)
    write_manifest(out / "manifest.csv", rows)
    faces = {}
    for sp in cfg.speaker_list():
        ls = speakers_mod.lip_style(sp, cfg.seed)
        units = fap.fapu({n: np.asarray(p) for n, p in
                          markers.scaled_neutral(ls.size, ls.mouth_width).items()})
        faces[sp.name] = {"role": sp.role, "mns_mm": units["MNS"] * 1024,
                          "mw_mm": units["MW"] * 1024}
    info = {"settings": asdict(cfg), "markers": markers_for(cfg.marker_set), "speakers": faces,
            "speakers_left_out": left_out}
    (out / "corpus.json").write_text(json.dumps(info, indent=1))
    log.info("demo corpus: %d utterances in %s", len(rows), out)
    return out / "manifest.csv"
