# Where the raw recordings are (default: the demo the demo_data pipeline writes) and their format.
raw_dir: ${runtime_params:raw_dir,${globals:raw_dir,${globals:data_root}/01_raw/demo}}
raw_format: sind        # sind: folders holding Ped_smoothed_tracks.csv; xy: text files of frame, id, x, y
frame_rate: 10.0        # frames per second of the files' frame numbers (xy: gives their time; SinD: must match the timestamps)
dt: 0.1001              # s, SinD's sample period; xy tracks are resampled onto it; also reachability's dt
strict: false           # true: stop at the first bad row or file instead of quarantining it

# Intersection of each recording: its first folder below raw_dir unless an entry lists it under
# `recordings` (glob patterns). `map` (relative to raw_dir) and `regions` (relative to the project)
# give the labeling oracle its regions; the demo's regions come from the demo_data pipeline.
intersections: {}

ingest:
  # causal: every track's vx, vy, ax, ay recomputed from its positions with samples ≤ t only (the
  # least-squares slope over causal_window rows; docs/data.md "Kinematics"); dataset: SinD's own
  # columns (smoothed, they look ~0.5 s ahead) and, for xy, the centred filter below (the paper's).
  kinematics: causal
  causal_window: 7      # rows of the causal slope: lag 0.3 s for the velocity, 0.6 s for the acceleration
  savgol_window: 7      # xy with kinematics dataset: centred Savitzky–Golay window (samples)
  savgol_order: 2
  gap_factor: 1.5       # xy only: a frame step above gap_factor × the file's median step splits a track
  # Physical plausibility: a row beyond these is quarantined (the SinD sample peaks at 73 m, 7.4 m/s, 4.0 m/s²).
  max_abs_position: 1.0e+7  # m, bound on |x| and |y| (admits UTM coordinates)
  max_speed: 12.5         # m/s, above the sprint record (12.4 m/s); also the check of frame_rate on xy files
  max_acceleration: 10.0  # m/s², about 1 g (SinD rows only: xy accelerations are derived)

filter:
  stationary_rule: both   # paper text: drop a track whose vx and vy are all exactly 0; either: the reference code
  max_speed_below: null   # optional (m/s): also drop tracks whose speed never reaches this

chunking:
  chunk_length: 50        # d_c, 4.9 s
  min_chunk_length: 2     # shorter last chunks are dropped (counted)

split:
  fractions: {train: 0.7, validation: 0.2, test: 0.1}   # of the tracks of each recording
  seed: 42
  test_recordings: []     # glob patterns of recordings held out whole for test

# Context of every chunk at its last observed time t₀ (docs/data.md, "Context"): the signal of the
# crosswalk the pedestrian is on or faces, the region at p₀, standing or walking. Past only.
context:
  standing_speed: 0.3     # m/s at t₀: slower is standing (the issue's measured split of CV errors)
  facing_distance: 5.0    # m: off a crosswalk, the nearest crosswalk at most this far is the one faced
  time_key: timestamp     # the light table's clock: timestamp(ms) = the tracks' timestamp_ms (raw_frame: RawFrameID / 3 × dt)
  light_files: ["TrafficLight*.csv", "Traffic_Lights.csv"]   # a recording's light file, in its folder
  recording_lights: {}    # light file (relative to raw_dir) → globs of the recordings it serves (folders without one)
  regions_file: regions.geojson   # in an intersection's folder below raw_dir when `intersections` gives none (the demo's)
  # intersection → crosswalk arm → the light columns governing it (its state when they agree).
  # The demo's own plan (ped_pipeline.demo.lights): one pedestrian light per arm.
  signals:
    Demo:
      N: ["Pedestrian Traffic light N"]
      E: ["Pedestrian Traffic light E"]
      S: ["Pedestrian Traffic light S"]
      W: ["Pedestrian Traffic light W"]
