# Paper environment: one distance threshold, 3, for both spaces; the single nearest chunk.
cluster:
  k_nearest: 1
  hdbscan:
    min_samples: 30         # the paper's (base: 10, chosen on SinD)
  threshold:
    rule: fixed
    fixed_value: 3.0
