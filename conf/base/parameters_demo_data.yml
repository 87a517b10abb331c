# Embedded demo intersection (docs/demo_data.md). The default size keeps the whole default
# `kedro run` within 10 minutes on 2 cores (benchmarks/bench_default_run.py): ~1,650 chunks.
demo:
  # The demo's raw folder, written only by the demo_data and demo pipelines, and only when
  # raw_dir (data_processing) is this folder (otherwise the run stops before it starts).
  output_dir: ${globals:data_root}/01_raw/demo
  seed: 20240601
  intersection: Demo          # the intersection's name (recordings Demo/demo_001 …)
  n_pedestrians: 220          # tracks in all; ~7.5 chunks of 50 steps each on average
  n_recordings: 4             # Demo/demo_001 … ; pedestrians are spread evenly over them
  recording_duration_s: 600.0
  behaviour_mix:              # fractions (normalised); counts are exact (largest remainder)
    cross_green: 0.25         # reaches the kerb on green, crosses in the crosswalk
    wait_then_cross: 0.20     # reaches the kerb on red, waits, crosses on green
    cross_red: 0.10           # crosses in the crosswalk against the light
    cross_diagonal: 0.10      # crosses the junction diagonally, outside the crosswalks
    walk_sidewalk: 0.25       # walks along a sidewalk (straight or round a corner)
    stand: 0.10               # stands on a sidewalk
  geometry:                   # metres, ground frame
    center: [50.0, 40.0]
    road_half_width: 8.0      # roads 16 m wide
    gap: 1.0                  # stop-line strip between the junction square and a crosswalk
    crosswalk_width: 4.0
    sidewalk_width: 4.0
    arm_length: 35.0          # roads and sidewalks reach this far from the centre
  lights:                     # fixed-time plan, two stages of half a cycle each (seconds)
    cycle_s: 60.0
    vehicle_yellow_s: 3.0
    all_red_s: 2.0
    pedestrian_green_s: 18.0
    pedestrian_flash_s: 6.0   # state 3 after the pedestrian green
  walking:
    speed_mean: 1.3           # m/s, free walking speed per person ~ N(mean, std) clipped
    speed_std: 0.15
    speed_min: 0.9
    speed_max: 1.8
    crossing_speed_factor: 1.05   # on a crosswalk with the light
    hurry_speed_factor: 1.15      # against the light, or diagonally
    leg_length_m: [4.0, 16.0]     # sidewalk walk before and after a crossing
    sidewalk_length_m: [25.0, 50.0]
    stand_duration_s: [30.0, 60.0]
    wait_s: [3.0, 30.0]           # at the kerb before the green
    reaction_s: [0.5, 2.0]        # green → stepping off the kerb
    kerb_offset_m: 0.5            # where a waiting pedestrian stands, before the crosswalk
  noise:
    jitter_m: 0.01            # position noise, correlated over ~1 frame
    drift_m: 0.03             # slow body drift (σ, ~1.5 s), also while standing or waiting
    sway_m: 0.015             # lateral gait sway amplitude at walking speed
    sway_hz: [0.8, 1.0]
  smoothing:
    speed_sigma_s: 0.7        # smooth starts and stops
    path_sigma_s: 0.6         # rounded corners
    velocity_window: 9        # Savitzky–Golay windows (samples) for v and a from the positions
    acceleration_window: 15
    order: 2
