"""The report's in-browser player: an utterance's audio with the outer-lip contours of ground
truth and of each method drawn from their FAP streams, in sync (plain JavaScript in the page,
``player.js``; no server, no CDN, works from file://).

The page carries per utterance the FAP streams (FAPU, rounded to integers, 100 fps, null
where invalid), the drawing's geometry (:func:`avmap.output.render.drawing_geometry`: the
linear map from FAPs to the outer contour's control points and the inner contour's rest
shape) and the audio as a 16 kHz WAV data URI.
"""
from __future__ import annotations

import base64
import html
import io
import json
from importlib import resources

import numpy as np
from scipy.io import wavfile

from avmap.frontend import features
from avmap.output import render

#: Sample rate (Hz) of the audio embedded in the page (speech needs no more to be judged).
AUDIO_RATE = 16000


def script() -> str:
    """The player's JavaScript as one <script> element (include once per page, at the end)."""
    return "<script>" + resources.files("avmap.output").joinpath("player.js").read_text() + "</script>"


def wav_data_uri(x: np.ndarray, rate: int) -> str:
    """Samples (N,) in [-1, 1] at ``rate`` Hz as a 16-bit 16 kHz WAV data URI."""
    y, new = features.to_rate(np.asarray(x, float), int(rate), AUDIO_RATE)
    buf = io.BytesIO()
    wavfile.write(buf, new, (np.clip(y, -1, 1) * 32767).astype(np.int16))
    return "data:audio/wav;base64," + base64.b64encode(buf.getvalue()).decode()


def _rows(values: np.ndarray) -> list:
    """(T, F) FAPU as lists of integers, None for a frame with a NaN."""
    return [None if not np.isfinite(r).all() else [int(round(v)) for v in r] for r in values]


def player_html(label: str, columns: list[str], truth: np.ndarray,
                tracks: dict[str, np.ndarray], wav: tuple[np.ndarray, int],
                colours: dict[str, str], selected: str | None = None) -> str:
    """One player: audio, lip canvas (ground truth beside the chosen method), a method
    selector, 0.5x / 1x speed and the FAP 52 trace with a cursor.

    columns: FAP names (F); truth (T, F) FAPU with NaN where invalid; tracks: {method: (T', F)}
    (cut or padded with NaN to T frames); wav: (samples, rate); colours: {method: CSS colour};
    selected: the method shown first (default: the first of ``tracks``).
    """
    n = len(truth)

    def fit(v):
        out = np.full((n, len(columns)), np.nan)
        out[:min(n, len(v))] = v[:n]
        return out

    data = {"fps": round(1 / features.STEP_S), "t0": features.WIN_S / 2,
            "faps": list(columns), **render.drawing_geometry(columns), "colours": colours,
            "tracks": {"ground truth": _rows(truth),
                       **{m: _rows(fit(v)) for m, v in tracks.items()}}}
    options = "".join(f"<option value='{html.escape(m)}'"
                      f"{' selected' if m == selected else ''}>{html.escape(m)}</option>"
                      for m in tracks)
    return (f"<div class='avmap-player'><p class='label'>{html.escape(label)}</p>"
            f"<audio controls preload='auto' src='{wav_data_uri(*wav)}'></audio>"
            "<div class='controls'>method <select>" + options + "</select> speed "
            "<button data-rate='0.5'>0.5x</button><button data-rate='1'>1x</button> "
            "<span class='clock'></span></div>"
            "<canvas class='lips' width='640' height='260'></canvas>"
            "<canvas class='trace' width='640' height='120'></canvas>"
            "<script type='application/json'>" + json.dumps(data).replace("</", "<\\/")
            + "</script></div>")
