"""The demo corpus: generated talking-face recordings, apart from the method.

- :mod:`avmap.demo.tts`: speech by espeak-ng (its C library through ctypes), with phoneme times;
- :mod:`avmap.demo.articulation`: a coarticulated model of eight lip articulators;
- :mod:`avmap.demo.face`: 50 markers at MPEG-4 FDPs moved by the articulators;
- :mod:`avmap.demo.realism`: the mechanisms that make takes behave like real speech;
- :mod:`avmap.demo.generator`: takes, their C3D / WAV files and truth, the whole corpus.
"""
