# Behaviour clusters and nearest-cluster indexes (docs/clusters.md). Paper values as defaults.
cluster:
  seed: 42
  history_splits: [train, validation]  # docs/method.md §8: history = train + validation tracks
  hdbscan:  # passed unchanged to sklearn.cluster.HDBSCAN
    min_cluster_size: 5
    min_samples: 10     # chosen on SinD train + validation tracks (docs/calibration.md "Settings chosen"); paper: 30
    metric: euclidean
    cluster_selection_method: eom
    cluster_selection_epsilon: 0.0
    allow_single_cluster: false
    copy: true  # never modify the input (silences sklearn's FutureWarning)
  annoy:
    n_trees: 10
    search_k: 1000
    metric: euclidean  # euclidean | angular | manhattan (the exact check supports these)
    n_jobs: 1  # one build thread: identical trees for a given seed
    block_elements: 4194304  # exact numpy neighbours: at most this many distances at once
  k_nearest: 1  # the paper: label of the single nearest chunk; > 1: majority of the k nearest
  threshold:  # one threshold per space, set by this rule (recorded in the index and the report)
    rule: loo_percentile  # loo_percentile | fixed (the paper: 3 for both spaces) | none
    percentile: 99.0  # of the leave-one-out nearest-neighbour distance of the history chunks
    fixed_value: 3.0
  report:
    silhouette_max_points: null  # null: all non-noise points; N: a seeded sample of N
