# The cluster methods, Table I, the figures and the Tianjin scenarios (docs/evaluation.md).
# The cluster methods run inside the reachability pipeline (list them in reachability.methods).
evaluation:
  setting: defaults          # name of this configuration in figures and summaries
  cluster_methods:           # raw_clusters (non-encoded) and transformer_clusters
    n_clusters: 2            # the k nearest clusters merged (chosen on SinD train + validation tracks (docs/calibration.md "Settings chosen"); paper: 1, the nearest)
    rotation: heading        # heading: chunks rotated to the pedestrian's heading (frame relative; chosen, as n_clusters) | none (paper)
    location_filter: null    # null (paper) | [[..], [..]]: own-intersection chunks through <p0, G>
    heading_tolerance: null  # null (paper) | rad: chunk heading within this of the pedestrian's
    raw_space: standardised  # standardised (cluster stage) | raw_units (paper); fitted per fold in CV
    union: false             # false: the n_clusters' chunks pooled, one set per step | true: each cluster its own set, the answer their union (docs/selection.md "Unions")
    overrides: {}            # per method, e.g. {transformer_clusters: {n_clusters: 2}}
  context_clusters:          # context_clusters: a cluster space within the pedestrian's context group (docs/selection.md)
    keys:                    # the key (chunk_context columns at t0), then each coarser key; after the last: the plain cluster method
      - [signal_state, region, motion]
      - [signal_state, motion]
      - [motion]
    space: transformer       # transformer: transformer_clusters' space and settings | raw: raw_clusters'
    min_history: 20          # fewer chunks selected under a key: the next, coarser key
    match_unknown: false     # false: a key holding an unknown value of the pedestrian is skipped | true: unknown matches unknown
  cv:
    retrain_encoder: false   # true: a new encoder per CV fold on its history (slow); false: reuse, reported
  table_i:
    labels: [cross_illegal, cross_now, not_cross]
    reference_method: baseline   # its median final area picks each scenario instance
    outlier_area: 1000.0         # m², the paper's conditioned average keeps sets below this
  figures:
    times: [1.0, 2.0, 3.0, 4.8]  # s, sets drawn in the scenario figures
    window: 12.0                 # m of view around each scenario's trajectory
    physics_a_max: [0.1, 0.25, 0.5, 0.75, 1.0]   # the physics-bound curve of inclusion vs area
  scenarios:                     # the paper's Table I tracks (held out by the sind environment)
    intersections: [Tianjin]     # evaluated alone, history from every other intersection
    frame: relative              # relative: other intersections' chunks translated to p0
    chunks:
      cross_illegal: Tianjin/scenarios/cross_illegal/P18#4
      cross_now: Tianjin/scenarios/cross_now/P24#3
      not_cross: Tianjin/scenarios/not_cross/P33#26
