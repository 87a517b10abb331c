# ETH/UCY raw files: frame ped x y, a row every 10 frames of 25 fps video (dt = 0.4 s, 2.5 Hz).
raw_format: ethucy
frame_rate: 25.0        # frames per second of the frame numbers
dt: 0.4                 # s, the annotation period: the rows are the grid, nothing is resampled

# The scene of each file (the "intersection" of the data model). The five evaluated scenes of the
# standard leave-one-scene-out protocol; uni_examples and crowds_zara03 only ever train.
intersections:
  eth: {recordings: ["*biwi_eth"]}
  hotel: {recordings: ["*biwi_hotel"]}
  univ: {recordings: ["*students001", "*students003"]}
  zara1: {recordings: ["*crowds_zara01"]}
  zara2: {recordings: ["*crowds_zara02"]}
  zara3: {recordings: ["*crowds_zara03"]}
  uni_examples: {recordings: ["*uni_examples"]}

chunking:
  chunk_length: 8       # the observed window: 8 frames = 3.2 s (the encoder's length follows)

split:
  # No test split: every scene is tested by leave-one-scene-out (reachability.cv_by), so the
  # training-only files reach history whole; validation tracks train the encoder's early check.
  fractions: {train: 0.8, validation: 0.2, test: 0.0}

ingest:
  # The causal slope's rows (docs/ethucy.md, "Kinematics at 2.5 Hz"). Base's 7 rows span 0.6 s at
  # SinD's 10 Hz but 2.4 s here (a velocity 1.2 s old). 3 rows at 0.4 s: the velocity lags 0.4 s
  # (base 0.3 s) with the same noise per metre of position noise (1.8 σ/s; base 1.9 σ/s).
  # Only this key is set: the env's parameters merge into base's key by key (settings.py: soft).
  causal_window: 3
