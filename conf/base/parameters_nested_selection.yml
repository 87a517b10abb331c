# Nested leave-one-intersection-out: kedro run --env=sind --pipelines=nested_selection
# (docs/calibration.md, "Nested leave-one-intersection-out"). Each intersection in turn is held
# out; every candidate of the grid gets the tune pipeline's objective (tune.objective: the mean
# calibrated area of its method at its coverage, inner CV by track) on the OTHER intersections'
# train + validation tracks; the smallest wins, the default method is the predictor's rule on
# them, and every method of reachability.methods is scored on the held-out tracks (split
# conformal: λ from the others' out-of-fold gauges). Run after data_processing and the
# reachability stage's label_chunks and build_instances nodes.
nested_selection:
  grid:                     # dotted parameter key: values; every combination is one candidate
    reachability.input_anchor: [pedestrian, history]
    evaluation.cluster_methods.rotation: [heading, none]
    evaluation.cluster_methods.n_clusters: [1, 2, 3]
    cluster.hdbscan.min_samples: [10, 30, 60]
    reachability.history: [matched, continuation]
  held_out: null            # intersections held out in turn (null: reachability.intersections, else all)
  levels: [0.90, 0.95, 0.99]  # coverage levels reported on each held-out intersection
