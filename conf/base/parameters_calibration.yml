# Conformal calibration of every method's reachable sets (docs/calibration.md), a node of the
# reachability stage after reachable_sets: cross-conformal with reachability.cv_folds, else split
# conformal (λ from the validation tracks, sets of train-only history: calibration_sets).
calibration:
  levels: [0.90, 0.95, 0.99]   # coverage levels q: λ_k = the ⌈(n+1)q⌉-th smallest gauge per step
  table_level: 0.95            # the level of the equal-coverage Table I (table_i_calibrated)
  resamples: 1000              # bootstrap resamples of tracks for the intervals
  interval: 0.90               # nominal coverage of those intervals
  seed: 42                     # resampling seed
  target: per_step             # per_step: λ_k per step (coverage at each step); whole_path: one λ from each instance's largest gauge over the steps (coverage of the whole path)
  # Coverage per context group (calibration_by_context, docs/calibration.md): the groups are the
  # combinations of these chunk_context columns (unknown is a value of its own).
  groups: [signal_state, motion]
  mondrian: null               # null: pooled λ only (the predictor's); [columns]: also λ per group of these columns (pooled where a group has too few gauges), reported beside the pooled
  flag_min_instances: 50       # the run summary flags a group with at least this many instances …
  flag_shortfall: 0.05         # … whose coverage is more than this under its level
