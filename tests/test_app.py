"""The use case every consumer takes (avmap.app.pipeline): an audio file heard as the model
set was trained, a block-wise method chosen, FAP streams in FAPU."""
import dataclasses

import numpy as np
import pytest
from scipy.io import wavfile

from avmap.app import modelset, pipeline, rhubarb_cli
from avmap.frontend import features
from avmap.synthesis import guard, methods, synthesize, vtln
from conftest import toy_model_set


@pytest.fixture
def toy(small_corpus, tmp_path):
    """A toy model set (FAP std 50, mean 0) on one demo take, and that take's WAV."""
    wav, out = small_corpus / "wav" / "s001_r1.wav", tmp_path / "models"
    out.mkdir()
    toy_model_set(wav, out)
    modelset.write_checksums(out)
    return modelset.open_model_set(out), wav


def test_a_method_that_needs_the_whole_utterance_is_replaced_and_the_reason_given(toy):
    ms, _ = toy
    assert pipeline.method_for(ms, "fhmmi-causal") == ("fhmmi-causal", None)
    name, why = pipeline.method_for(ms, "fhmmi-smoothed")
    assert name == methods.PAPER and "the method fhmmi-smoothed" in why and "--method" in why
    smoothed = dataclasses.replace(ms, default_method="fhmmi-smoothed")
    name, why = pipeline.method_for(smoothed)
    assert name == methods.PAPER and "default method fhmmi-smoothed" in why
    assert pipeline.method_for(ms) == (ms.default_method, None)


def test_a_file_becomes_the_registry_methods_frames_in_fapu(toy):
    """The tracks are the method's standardised frames de-standardised by the model set's
    statistics, one per 10 ms frame of the file; the file's rate and length are kept."""
    ms, wav = toy
    heard = pipeline.hear(ms, wav)
    rate = features.wav_rate(wav)
    n = features.read_wav(wav)[0].size
    assert heard.file_rate == rate and heard.warp == 1.0 and not heard.silent
    assert heard.duration_s == pytest.approx(n / rate)
    assert len(heard.features) == features.frame_count(n, rate)
    tracks = pipeline.synthesize(ms, heard, "fhmmi-causal", block=50)
    z = synthesize.synthesize_method(ms.bank, heard.features, ms.synthesis, "fhmmi-causal",
                                     ms.window, block=50)
    assert tracks.columns == ms.standardiser.visual_columns and tracks.method == "fhmmi-causal"
    np.testing.assert_array_equal(tracks.values, z * 50.0)          # std 50, mean 0
    assert np.all(np.diff(tracks.times) == pytest.approx(features.STEP_S))
    assert set(tracks.as_dict()) == set(tracks.columns)


def test_the_vocal_tract_warp_is_searched_when_asked(toy):
    ms, wav = toy
    heard = pipeline.hear(ms, wav, vtln_search=True)
    x, rate = features.to_rate(*features.read_wav(wav), ms.norm.get("audio_rate"))
    warp, _ = vtln.choose_warp(ms, x, rate)
    assert heard.warp == warp and warp in vtln.WARPS
    np.testing.assert_array_equal(heard.features,
                                  vtln.standardised_features(ms, x, rate, warp))


def test_a_silent_file_is_the_face_at_rest_without_a_voice_warning(toy, tmp_path):
    ms, _ = toy
    wav = tmp_path / "silence.wav"
    wavfile.write(wav, 16000, np.zeros(16000, np.int16))
    heard = pipeline.hear(ms, wav)
    assert heard.silent
    tracks = pipeline.synthesize(ms, heard, "fhmmi-causal")
    assert tracks.values.shape == (len(heard.features), len(tracks.columns))
    assert not tracks.values.any()
    with pipeline.Listening(ms, wav) as listening:
        streamed = np.vstack(list(pipeline.fap_blocks(ms, listening, "fhmmi-causal", block=30)))
    assert listening.silent and listening.voice_warning() is None
    np.testing.assert_array_equal(streamed, tracks.values)


def test_a_file_listened_to_a_block_at_a_time_is_heard_and_synthesised_as_a_whole(
        toy, monkeypatch):
    """Listening to a file (features read, analysed and synthesised as the blocks are drawn;
    1 s blocks here, 30 s by default) gives the features of the whole file, the same FAPs as
    the whole file's synthesis, its length, level and voice warning, bit for bit."""
    ms, wav = toy
    monkeypatch.setattr(features, "BLOCK_S", 1)
    heard = pipeline.hear(ms, wav)
    whole = pipeline.synthesize(ms, heard, "fhmmi-causal", block=40)
    with pipeline.Listening(ms, wav) as listening:
        assert listening.frames == len(heard.features)
        assert listening.duration_s == heard.duration_s
        blocks = list(listening)
    assert len(blocks) > 2 and max(map(len, blocks)) <= 101
    np.testing.assert_array_equal(np.vstack(blocks), heard.features)
    np.testing.assert_array_equal(listening.energy, heard.features[:, 0])
    assert listening.peak_dbfs == heard.peak_dbfs and not listening.silent
    score = guard.voice_score(ms.bank, heard.features)
    assert listening.voice_warning() == guard.warning(score, ms.voice)
    with pipeline.Listening(ms, wav) as listening:
        streamed = list(pipeline.fap_blocks(ms, listening, "fhmmi-causal", block=40))
    assert len(streamed) > 2
    np.testing.assert_array_equal(np.vstack(streamed), whole.values)


def test_a_file_that_starts_silent_is_synthesised_once_it_is_loud(toy, tmp_path, monkeypatch):
    """The FAP blocks of a file whose first seconds are digital silence are held until it is
    loud, then given: the whole file's synthesis, not the face at rest."""
    ms, wav = toy
    rate, x = wavfile.read(wav)
    quiet = tmp_path / "late.wav"
    wavfile.write(quiet, rate, np.concatenate([np.zeros(3 * rate, x.dtype), x]))
    monkeypatch.setattr(features, "BLOCK_S", 1)
    whole = pipeline.synthesize(ms, pipeline.hear(ms, quiet), "fhmmi-causal", block=40)
    with pipeline.Listening(ms, quiet) as listening:
        streamed = np.vstack(list(pipeline.fap_blocks(ms, listening, "fhmmi-causal",
                                                      block=40)))
    assert not listening.silent and np.abs(streamed[-100:]).max() > 0
    np.testing.assert_array_equal(streamed, whole.values)


def test_rhubarb_falls_back_as_avmap_synthesize_does(toy, tmp_path, capsys):
    """A model set whose default method needs the whole utterance: the Rhubarb drop-in makes
    its cues with the paper's method and says so (it used to fail)."""
    ms, wav = toy
    modelset.write_synthesis(ms.directory, dataclasses.asdict(ms.synthesis), "fhmmi-smoothed",
                             "fhmmi-causal")
    modelset.write_checksums(ms.directory)
    out = tmp_path / "cues.tsv"
    assert rhubarb_cli.main(["--models", str(ms.directory), "-o", str(out), str(wav)]) == 0
    assert out.read_text().strip()
    assert f"synthesising with {methods.PAPER}" in capsys.readouterr().err
