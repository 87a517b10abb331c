# Replay of one recording through the run's predictor, tick by tick at 10 Hz (docs/predict.md,
# "Replay"): kedro run --pipelines=replay after a run; ped-pipeline replay for any track file.
replay:
  recording: null     # a recording of `tracks` (its `recording` value); null: the one with most test tracks
  from_s: null        # first tick (s of the recording); null: when the first pedestrian's window fills
  to_s: null          # last tick (s); null: from_s + span_s
  span_s: 60.0
  methods: null       # null: the predictor's default (transformer_clusters)
  level: null         # calibration level of the sets; null: the run's lowest calibrated level
  realtime: false     # true: pace the ticks at 10 Hz; false: as fast as possible
  budget_ms: 100.0    # a tick over this counts as over budget (10 Hz)
  threads: 1          # torch threads while replaying (1: one core); null: as the process has them
