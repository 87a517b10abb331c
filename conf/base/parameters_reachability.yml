# Reachable sets of the methods that need no learning: baseline, labeling oracle, physics bound
# (docs/selection.md), and the cluster methods (docs/evaluation.md).
reachability:
  methods: [baseline, labeling, raw_clusters, transformer_clusters, physics]   # names of the method table (+ all_history), physics, learned_centre
  history: matched        # matched: the selected chunk itself (the paper; chosen on SinD train + validation tracks (docs/calibration.md "Settings chosen")); continuation: the 50 rows after its end
  steps: 48               # R_1..R_48 = 4.8 s ahead of p0
  intersections: null     # evaluate only these intersections' tracks (null: all)
  cv_folds: null          # null: test split only; F: F-fold cross-validation by track
  cv_by: track            # with cv_folds: track (F folds by track) | intersection (one fold per intersection, history from the others)
  n_jobs: -1              # process pool size for the instances (-1: all cores, 1: no pool); local Ray's cores
  backend: process        # process: a local process pool; ray: Ray tasks (extra `ray`, docs/scale.md)
  seed: 42                # fold assignment
  progress: true          # progress: a tqdm bar on a terminal, else a log line every 30 s
  input_anchor: pedestrian  # pedestrian: inputs u_i[k] - u_i[0] + v0 (chosen on SinD train + validation tracks (docs/calibration.md "Settings chosen")); history: chunks as recorded (the paper)
  v0: measured            # v0 of the physics bound and the anchor: measured (the tracks' column: causal with ingest.kinematics causal) | causal (backward difference of past positions)
  v0_rows: 8              # causal v0: backward difference over this many observed rows (0.8 s)
  baseline:
    zone_generators: null # polyline must pass through <p0, G>; null: options.x0_generators (paper)
  labeling:
    zone_generators: [[2.0, 0.0, 1.0], [0.0, 2.0, 0.6]]   # location filter (paper)
    heading_tolerance: 0.39269908169872414                 # pi/8 rad, wrapped at +-pi
  physics:
    a_max: 0.5            # m/s^2 per axis, or auto: smallest a_max reaching `target` at 4.8 s
    target: 0.95          # on the validation tracks' instances (auto only)
    frame: axis           # axis: acceleration box on the world axes; heading: turned to the pedestrian's heading
  learned_centre:         # method learned_centre: the physics box centred on a forecast (docs/method.md "Learned centre")
    alpha: 300.0          # ridge penalty (standardised features; chosen on SinD: fitted on train, scored on validation)
    lags: [1, 2, 4, 8, 16, 32, 49]   # observed rows before p0 whose positions (from p0) are features
    heading_rows: 8       # rows of the causal velocity that set the heading frame
  regions:                # regions derived from lanelet2 maps
    sidewalk_width: 8.0   # m, band around the carriageway (reference code)
    crosswalk_margin: 1.5 # m, map crosswalks widened into the road
  options:                # ped_pipeline.reachability.ReachabilityOptions
    order: 50
    x0_generators: [[0.5, 0.0, 0.25], [0.0, 0.5, 0.15]]
    noise: fitted         # fitted | paper | [[w1x, ...], [w1y, ...]]
    noise_quantile: 1.0
    input_set: deviation  # deviation | signed_max (paper code)
    input_definition: finite_difference   # finite_difference | measured (paper)
    frame: relative       # relative | absolute (paper)
    zp_reduction: null    # null: the exact Z_P; N: a Girard order of a sound outer approximation
                          # dt: the top-level dt (parameters_data_processing.yml)
