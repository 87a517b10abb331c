# Paper environment (docs/paper_environment.md). Runs on the demo (`kedro run --env=paper`) and on
# SinD (`kedro run --env=paper --params=raw_dir=data/sind/01_raw`): Kedro takes one --env, so the SinD
# intersection mapping and hold-outs of conf/sind are repeated here (harmless on the demo).
ingest:
  kinematics: dataset       # SinD's smoothed vx … ay as published (they look ahead; base: causal)

filter:
  stationary_rule: either   # the reference code: drop a track if vx or vy is identically 0

intersections:              # conf/sind's mapping (base keeps Demo)
  Changchun:
    map: Changchun/Changchun_Pudong.osm
    regions: conf/sind/regions/Changchun.geojson
  Chongqing:
    map: Chongqing/NR_ll2.osm
  Tianjin:
    map: Tianjin/mapfile-Tianjin.osm

split:
  # Kept: split by track 70/20/10 (the paper's chunk-level split leaks; not reproduced).
  test_recordings: ["Tianjin/scenarios/*", "Tianjin/8_02_1"]
