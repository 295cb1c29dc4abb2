$schema: "https://json-schema.org/draft/2020-12/schema"
description: avmap pipeline configuration
type: object
additionalProperties: false
properties:
  results:
    type: string
    default: results
    description: folder for every output of the pipeline
  utterances_per_job:
    type: integer
    minimum: 1
    default: 16
    description: >-
      utterances processed by one front-end job (each job pays one Python start-up; a config
      or input change reruns the batches it touches)
  corpus:
    type: object
    additionalProperties: false
    default: {}
    properties:
      manifest:
        type: string
        default: ""
        description: path of a corpus manifest.csv; empty = generate the demo corpus
      demo:
        type: object
        additionalProperties: false
        default: {}
        description: settings of the demo corpus generator (avmap.corpus.CorpusConfig)
        properties:
          seed: {type: integer, default: 1}
          sentences: {type: integer, minimum: 1, default: 12}
          repetitions: {type: integer, minimum: 2, default: 5}
          test_sentences: {type: integer, minimum: 0, default: 3}
          mocap_rate: {type: number, exclusiveMinimum: 20, default: 75.0}
          audio_rate: {type: integer, minimum: 8000, default: 44100}
          marker_set: {type: string, enum: [full, reduced], default: full}
          noise_mm: {type: number, minimum: 0}
          head_rotation_deg: {type: number, minimum: 0}
          head_translation_mm: {type: number, minimum: 0}
          gaps_per_file: {type: integer, minimum: 0}
          long_gap_fraction: {type: number, minimum: 0, maximum: 1}
          spikes_per_file: {type: integer, minimum: 0}
  frontend:
    type: object
    additionalProperties: false
    default: {}
    properties:
      labels:
        type: object
        additionalProperties: {type: string}
        default: {}
        description: FDP name -> marker label in the C3D files, where they differ
      required:
        type: array
        items: {type: string}
        minItems: 1
        default: ["8.1", "8.2", "8.3", "8.4"]
        description: FDPs a take must have (8.3 and 8.4 give the mouth width)
      head_markers:
        type: array
        items: {type: string}
        default: ["11.1", "11.2", "11.3", "11.4", "11.5"]
        description: rigid head markers; fewer than 3 present skips head compensation
      up_axis:
        type: string
        enum: [x, y, z, -x, -y, -z]
        default: z
        description: the capture volume's vertical axis
      neutral_s: {type: number, exclusiveMinimum: 0, default: 0.25,
                  description: leading seconds of each take that show the neutral face}
      max_gap_s: {type: number, minimum: 0, default: 0.2,
                  description: longest marker gap that is filled}
      spike_threshold_mm: {type: number, exclusiveMinimum: 0, default: 5.0}
      lowpass_hz: {type: number, exclusiveMinimum: 0, default: 15.0}
      mns_mm:
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
        description: mouth-nose separation when markers 9.15 / 2.2 are absent
      av_offset_s: {type: number, default: 0.0}
      max_length_mismatch_s: {type: number, minimum: 0, default: 0.1}
      deltas:
        type: string
        enum: [centred, causal]
        default: centred
        description: >-
          audio deltas and delta-deltas over +-2 frames around t (centred: 4 frames of
          look-ahead, 40 ms of delay) or delayed so that frame t needs no later audio (causal)
  clustering:
    type: object
    additionalProperties: false
    default: {}
    description: subsets by visual k-means (passes 1 and 2) and audio sub-clusters
    properties:
      n_pass1: {type: integer, minimum: 1, default: 40}
      n_pass2: {type: integer, minimum: 1, default: 40}
      n_audio: {type: integer, minimum: 1, default: 6}
      min_run_s: {type: number, exclusiveMinimum: 0, default: 0.05}
      window: {type: integer, minimum: 3, default: 13, description: odd number of frames}
      min_windows: {type: integer, minimum: 2, default: 20}
      seed: {type: integer, default: 0}
  fhmm:
    type: object
    additionalProperties: false
    default: {}
    description: Fused HMM of each subset and the training shards
    properties:
      n_audio_states: {type: integer, minimum: 1, default: 4}
      n_visual_states: {type: integer, minimum: 1, default: 3}
      n_visual_mix: {type: integer, minimum: 1, default: 2}
      n_coupling_mix: {type: integer, minimum: 1, default: 2}
      covariance_type: {type: string, enum: [diag, full], default: diag}
      n_iter: {type: integer, minimum: 1, default: 20}
      tol: {type: number, exclusiveMinimum: 0, default: 0.01}
      var_floor: {type: number, exclusiveMinimum: 0, default: 0.01}
      n_segmental: {type: integer, minimum: 0, default: 5}
      seed: {type: integer, default: 0}
      shard_size: {type: integer, minimum: 1, default: 10,
                   description: visual classes per training job}
      max_windows: {type: integer, minimum: 2, default: 5000,
                    description: larger subsets train on a seeded sample of this many windows}
  synthesis:
    type: object
    additionalProperties: false
    default: {}
    description: synthesis by Fused HMM inversion
    properties:
      k1: {type: number, minimum: 0, default: 0.8}
      k2: {type: number, minimum: 0, default: 0.2}
      tol: {type: number, exclusiveMinimum: 0, default: 0.001}
      max_iter: {type: integer, minimum: 1, default: 20}
      assembly:
        type: string
        enum: [auto, fhmmi-middle, fhmmi-overlap-add, fhmmi-causal, fhmmi-smoothed]
        default: auto
  baselines:
    type: object
    additionalProperties: false
    default: {}
    properties:
      ridge_alphas: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 1,
                     default: [0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0]}
      gmm_components: {type: integer, minimum: 1, default: 16}
      gmm_pca_dims: {type: integer, minimum: 1, default: 24}
      seed: {type: integer, default: 0}
