# Paper environment: one distance threshold, 3, for both spaces; the single nearest chunk.
cluster:
  k_nearest: 1
  threshold:
    rule: fixed
    fixed_value: 3.0
