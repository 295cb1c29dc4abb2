"""The demo corpus: generated talking-face recordings, apart from the method.

- :mod:`avmap.demo.tts`: speech by espeak-ng (its C library through ctypes), with phoneme times;
- :mod:`avmap.demo.speakers`: the demo's speakers, their voices and faces;
- :mod:`avmap.demo.realism`: the mechanisms that make takes behave like real speech;
- :mod:`avmap.demo.generator`: takes, their C3D / WAV files and truth, the whole corpus.

The lips move by the parametric face of :mod:`avmap.face`.
"""
