# The software of every rule, for `snakemake --software-deployment-method conda` (the default
# run uses the venv of the README instead). The same bounds as pyproject.toml (checked by
# tests/test_config.py, which names what the rules do without); the scripts
# import avmap from the repository's src/ folder, so the package itself needs no install.
channels:
  - conda-forge
dependencies:
  - python >=3.10
  - numpy >=1.26,<3
  - scipy >=1.11,<2
  - scikit-learn >=1.4,<2
  - hmmlearn >=0.3.3,<0.4
  - pandas >=2.1,<4
  - pyarrow >=14,<30
  - pyyaml >=6,<7
  - jsonschema >=4,<5
  - matplotlib-base >=3.8,<4
  - pillow >=9,<14
  - numba >=0.60,<1
  - imageio-ffmpeg >=0.5,<0.7
  - selenium >=4.20,<5
  - joblib >=1.3,<2
  - threadpoolctl >=3,<4
  - pysoundfile >=0.12,<0.15
  - pip
  - pip:
      - python_speech_features==0.6
      - c3d>=0.6,<0.7
      - espeakng-loader>=0.2.4,<0.3
      - pocketsphinx>=5.0,<6
