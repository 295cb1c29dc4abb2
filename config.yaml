# avmap pipeline configuration. Every key is described in workflow/schemas/config.schema.yaml.
results: results

corpus:
  # Path to a corpus manifest.csv (see README, "Bring your own corpus").
  # Leave empty to generate the demo corpus below into results/corpus/.
  manifest: ""
  demo:
    seed: 1
    sentences: 12          # S phoneme-balanced sentences (paper: 129)
    repetitions: 5         # reps 1-4 train, rep 5 validation
    test_sentences: 3      # M other sentences for test (paper: 9)
    mocap_rate: 75.0       # Hz
    audio_rate: 44100      # Hz
    marker_set: full       # full (50 FDP markers) or reduced (8.1-8.4, no head markers)

frontend:
  labels: {}               # FDP name -> marker label in the C3D files, where they differ
  required: ["8.1", "8.2", "8.3", "8.4"]
  head_markers: ["11.1", "11.2", "11.3", "11.4", "11.5"]
  up_axis: z               # the capture volume's vertical axis (x, y, z, -x, -y, -z)
  neutral_s: 0.25          # leading seconds of every take that show the neutral face
  max_gap_s: 0.2           # longer marker gaps are not filled; their frames become invalid
  spike_threshold_mm: 5.0
  lowpass_hz: 15.0         # zero-phase low-pass of FAP tracks before resampling to 100 fps
  mns_mm: null             # mouth-nose separation when markers 9.15 / 2.2 are absent
  av_offset_s: 0.0         # audio start minus mocap start, added to a manifest's offset_s
  max_length_mismatch_s: 0.1
