# Leave-one-scene-out over the five standard scenes (docs/ethucy.md): fold i = the i-th scene in
# sorted order (eth, hotel, univ, zara1, zara2); its history and calibration gauges come from the
# other scenes, plus zara3 and uni_examples. 12 predicted frames = 4.8 s.
reachability:
  intersections: [eth, hotel, univ, zara1, zara2]
  cv_folds: 5           # required for CV; with cv_by: intersection the folds are the scenes
  cv_by: intersection
  steps: 12
  v0: causal            # v0 from the last two observed positions (p0 - p_-1) / dt
  v0_rows: 1
