# A corpus unlike the demo: its own marker labels, only the four outer-lip markers 8.1-8.4,
# no head markers (the head on a rest), motion capture at 120 Hz and audio at 16 kHz.
# Make one like it (README, "Bring your own corpus"):
#   avmap demo-corpus my_corpus --marker-set reduced --mocap-rate 120 --audio-rate 16000 \
#     --label 8.1=UpperLip --label 8.2=LowerLip --label 8.3=LMouth --label 8.4=RMouth
# Run the pipeline on it (these keys override config.yaml):
#   snakemake --cores 2 --configfile examples/own_corpus.yaml
results: results_own
corpus:
  manifest: my_corpus/manifest.csv   # relative to where snakemake runs, or absolute
frontend:
  labels: {"8.1": "UpperLip", "8.2": "LowerLip", "8.3": "LMouth", "8.4": "RMouth"}
  required: ["8.1", "8.2", "8.3", "8.4"]
  head_markers: []                   # none captured: head-motion compensation is skipped
  up_axis: z                         # the capture volume's vertical axis
  mns_mm: 20.0                       # mouth-nose separation: no 9.15 / 2.2 markers here
