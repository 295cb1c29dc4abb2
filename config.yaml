# avmap pipeline configuration. Every key is described in workflow/schemas/config.schema.yaml.
results: results
utterances_per_job: 64   # front-end jobs: ceil(takes / this), of about equal work

report:
  screenshots: false       # true: browser screenshots of report.html (needs chromium)

corpus:
  # Path to a corpus manifest.csv (see README, "Bring your own corpus").
  # Leave empty to generate the demo corpus below into results/corpus/.
  manifest: ""
  demo:
    seed: 1
    sentences: 12          # S phoneme-balanced sentences (paper: 129)
    repetitions: 5         # reps 1-4 train, rep 5 validation
    test_sentences: 9      # M other sentences for test (as the paper)
    adaptation_takes: 10   # training sentences each new speaker reads once (adaptation split)
    mocap_rate: 75.0       # Hz
    audio_rate: 44100      # Hz
    marker_set: full       # full (50 FDP markers) or reduced (8.1-8.4, no head markers)
    realism: realistic     # realistic (styles, take variation, ... below) or clean (none)
    # Who speaks: a voice (espeak-ng voice, variant, pitch, rate; vocal-tract length warp,
    # spectral tilt dB/octave, room RT60 s, SNR dB) and a face (size; seed: the lip style).
    # Role train: training, validation and test takes; role new: the new_speaker split.
    # festival:<voice>: a voice built from a person's recordings (Debian packages festival,
    # festvox-us-slt-hts, festvox-kdlpc16k, festvox-kallpc16k; `make voices` installs them);
    # where one is not installed its speaker is left out, said in the log and corpus.json.
    # At most 4 training speakers with 5 repetitions: the validation take's speaker then
    # read the same sentence in training (take r of sentence s: training speaker (s + r) mod n).
    speakers:
      - {name: ava, role: train, voice: en-us, variant: f1, pitch: 62, rate: 1.0, vtl: 1.08, tilt_db: 0.0, rt60_s: 0.0, snr_db: 45.0, size: 0.95, seed: 1}
      - {name: ben, role: train, voice: en-gb-x-rp, variant: m3, pitch: 42, rate: 0.95, vtl: 0.95, tilt_db: -2.0, rt60_s: 0.25, snr_db: 35.0, size: 1.05, seed: 2}
      - {name: cal, role: train, voice: en-us-nyc, variant: m1, pitch: 48, rate: 1.08, vtl: 1.0, tilt_db: 1.5, rt60_s: 0.0, snr_db: 40.0, size: 1.0, seed: 3}
      - {name: dee, role: new, voice: en-gb-scotland, variant: f4, pitch: 58, rate: 0.92, vtl: 1.14, tilt_db: -3.0, rt60_s: 0.4, snr_db: 25.0, size: 0.9, seed: 4}
      - {name: eli, role: new, voice: en-029, variant: m7, pitch: 40, rate: 1.05, vtl: 0.9, tilt_db: 2.5, rt60_s: 0.15, snr_db: 20.0, size: 1.1, seed: 5}
      - {name: gus, role: train, voice: "festival:ked_diphone", rate: 1.0, vtl: 1.0, tilt_db: -1.0, rt60_s: 0.0, snr_db: 35.0, size: 1.05, seed: 7}
      - {name: fay, role: new, voice: "festival:cmu_us_slt_arctic_hts", rate: 1.0, vtl: 1.0, tilt_db: 0.0, rt60_s: 0.2, snr_db: 40.0, size: 0.95, seed: 6}
      - {name: hal, role: new, voice: "festival:kal_diphone", rate: 1.0, vtl: 1.0, tilt_db: 1.0, rt60_s: 0.3, snr_db: 30.0, size: 1.0, seed: 8}

frontend:
  labels: {}               # FDP name -> marker label in the C3D files, where they differ
  required: ["8.1", "8.2", "8.3", "8.4"]
  head_markers: ["11.1", "11.2", "11.3", "11.4", "11.5"]
  up_axis: z               # the capture volume's vertical axis (x, y, z, -x, -y, -z)
  neutral_s: 0.25          # seconds of every take that show the neutral face
  neutral: start           # measured at the start of each take, or in its first silence
  max_gap_s: 0.2           # longer marker gaps are not filled; their frames become invalid
  spike_threshold_mm: 5.0
  lowpass_hz: 15.0         # zero-phase low-pass of FAP tracks before resampling to 100 fps
  mns_mm: null             # mouth-nose separation when markers 9.15 / 2.2 are absent
  av_offset_s: 0.0         # audio start minus mocap start, added to a manifest's offset_s
  max_length_mismatch_s: 0.1
  deltas: centred          # centred (4 frames = 40 ms of audio look-ahead) or causal (none)
  cmvn: none               # per-utterance feature normalisation: none, mean, meanvar
  speaker_norm: none       # per-speaker feature normalisation: none, meanvar
  audio: mfcc              # audio front end: mfcc, whisper-base, mfcc+whisper-base (the encoder: offline only)
  encoder_dims: 64         # the encoder's states reduced to this many (PCA of the training takes)
  encoder_dir: null        # the encoder's weights folder; null: the installed wheels
  phone_features: none     # beside the MFCCs: none, pocketsphinx (offline only)
  augment: 2               # copies of each training take in other voices (schema default 0: none)
  augment_seed: 0
  audio_rate: 16000        # Hz every WAV is resampled to (features 0-8 kHz); null: the training WAVs' usual rate

clustering:
  n_pass1: 40              # visual k-means classes of single frames (pass 1)
  n_pass2: 40              # visual k-means classes of transition windows (pass 2)
  n_audio: 6               # audio sub-classes per visual class (up to 480 subsets)
  min_run_s: 0.05          # a pass-1 class owns the windows of runs at least this long
  window: 13               # frames per window: 6 back, current, 6 ahead
  min_windows: 20          # smaller classes are left out, smaller sub-classes merged
  seed: 0

fhmm:
  n_audio_states: 4        # left-right audio component HMM
  n_visual_states: 3       # left-right visual component HMM
  n_visual_mix: 2          # Gaussians per visual state
  n_coupling_mix: 2        # Gaussians of the coupling distribution per audio state
  covariance_type: diag    # diag or full
  n_iter: 20               # Baum-Welch iterations of each component HMM
  tol: 0.01
  var_floor: 0.01          # variance floor, in units of the standardised features
  n_segmental: 5           # segmental k-means rounds refining the audio HMM's flat start
  seed: 0
  shard_size: 10           # visual classes per training job
  max_windows: 5000        # larger subsets train on a seeded sample of this many windows
  map_tau: 0               # > 0: subsets MAP-adapted from their visual class (frames)

synthesis:
  k1: 0.8                  # weight of log P(O^v | U^a), the coupling along the audio path
  k2: 0.2                  # weight of log P(O^v | visual HMM)
  tol: 0.01                # EM stops when no coordinate moves more (standardised units)
  max_iter: 5
  methods: core            # core (the default set) or all (every method: the ablation)
  assembly: auto           # auto (best on validation) or a method, e.g. fhmmi-middle
  stream_max_delay_ms: 172.5  # avmap stream / serve's default: the best streamable within this
  n_best: 3                # fhmmi-soft-*: candidate subsets per window, mixed by posterior
  subset_scale: 0.02       # their posterior: softmax(subset_scale x window Viterbi score)
  hybrid_calibration: 32   # fhmmi-hybrid-*: training utterances calibrating the FHMM precisions
  hybrid_folds: 5          # ... one fold of this many, inverted by FHMMs trained without it (1: in-sample)
  hybrid_expert: mlp       # fhmmi-hybrid-*: the window regression fused with: mlp or ridge

baselines:
  ridge_alphas: [0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0]
  gmm_components: 16
  gmm_pca_dims: 24
  gmm_max_frames: 40000    # the GMMs fit on an even stride of at most this many frames
  mlp_hidden: 256          # window MLP (mlp baseline, hybrid expert): ReLU units
  mlp_alphas: [3.0, 10.0, 30.0]   # its L2 penalties, chosen on held-out utterances
  mlp_pca_dims: 128        # whitened PCA of the audio window it reads
  mlp_max_frames: 100000   # it trains on an even stride of at most this many frames
  seed: 0

adaptation:                # avmap adapt, and the curve on the adaptation split (results/adaptation.csv)
  takes: [0, 1, 3, 10]     # adaptation takes per new speaker the curve measures
  tau: 300.0               # regression prior weight (frames), fixed: more takes, more adaptation
  fhmm_tau: 5.0            # relevance (frames) of the Fused HMMs' trained visual / coupling means
  audio: none              # audio transform beside the lips: none, fmllr, fmllr-diag
  voice: fmllr-diag        # audio transform of a voice alone (avmap adapt --wav)
  recalibrate: true        # the hybrid's trust in the adapted FHMMs from held-out adaptation windows
  max_folds: 5             # folds over the adaptation takes (held-out residuals, trust)

mouth_shapes:              # Rhubarb shapes from the audio (needs phone alignments in the corpus)
  hidden: 256              # classifier: ReLU units
  alpha: 1.0               # its L2 penalty
  seed: 0
