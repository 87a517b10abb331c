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
  # Locally adaptive calibration (docs/calibration.md, "Locally adaptive calibration"): with
  # enabled, also every method as <method>_adaptive, its gauges divided by a difficulty d_k(x)
  # (the predicted median constant-velocity residual) fitted on train tracks only, λ from the
  # normalised gauges, reported beside the plain calibration.
  adaptive:
    enabled: false             # true: the <method>_adaptive rows (difficulty_models, calibration_difficulty)
    features: [speed, acceleration, heading_change, window_speed, signal_state, signal_age_s, region, crosswalk_remaining_m, motion, time_standing_s]
    v0_rows: 8                 # rows of the causal velocity of the motion features and of the residual
    floor_m: 0.05              # m added to the residual before its log (the model's target)
    quantiles: [0.5, 0.9]      # candidate quantiles of the residual that d_k(x) predicts …
    exponents: [0.0, 0.25, 0.5, 0.75, 1.0]   # … and exponents γ of d_k(x)^γ (0: plain): the pair chosen on the train tracks
    selection_level: 0.95      # the inner selection's level: calibrated disc area ÷ plain, held-out train tracks
    inner_folds: 3             # folds by track of that inner selection
    step_stride: 3             # fitted at every 3rd step and the last (k is a feature of the model)
    max_iter: 200              # HistGradientBoostingRegressor (L1 loss): boosting iterations …
    learning_rate: 0.05        # … learning rate …
    max_leaf_nodes: 15         # … leaves per tree …
    min_samples_leaf: 40       # … fewest training rows in a leaf …
    seed: 0                    # … random state
  flag_min_instances: 50       # the run summary flags a group with at least this many instances …
  flag_shortfall: 0.05         # … whose coverage is more than this under its level
