# SinD: `kedro run --env=sind` reads the sample in data/sind/01_raw; --params=raw_dir=<SinD Data folder> reads another.
raw_format: sind

intersections:
  Changchun:
    map: Changchun/Changchun_Pudong.osm
    regions: conf/sind/regions/Changchun.geojson
  Chongqing:
    map: Chongqing/NR_ll2.osm            # lanelet2 zebra ways give the crosswalks
  Tianjin:
    map: Tianjin/mapfile-Tianjin.osm     # the older map whose relations name the regions

split:
  # The paper's three scenario tracks and its test recording never reach training or history.
  test_recordings: ["Tianjin/scenarios/*", "Tianjin/8_02_1"]

# Which lights govern each crosswalk (docs/data.md, "Context", with the evidence).
context:
  # The scenario tracks P18, P24, P33 are recording 8_02_1's (same frames); its light file is there.
  recording_lights:
    Tianjin/8_02_1/TrafficLight_8_2_1.csv: ["Tianjin/scenarios/*"]
  signals:
    # Pedestrians share the vehicle lights (SinD's README); doc/"Ground Coordinate System and
    # Traffic Light Distribution.png" (SOTIF-AVLab/SinD) puts lights 1, 8 at the north approach and
    # 4, 5 at the south one (equal in every row: the north–south phase), 2, 3, 6, 7 at the west and
    # east ones. A crosswalk walks with the traffic parallel to it (inferred: docs/data.md).
    Tianjin:
      W: &tianjin_north_south ["Traffic light 1", "Traffic light 4", "Traffic light 5", "Traffic light 8"]
      E: *tianjin_north_south
      N: &tianjin_east_west ["Traffic light 2", "Traffic light 3", "Traffic light 6", "Traffic light 7"]
      S: *tianjin_east_west
    # Four pedestrian lights, equal in every row (an all-pedestrian phase): each crosswalk their state.
    Chongqing:
      N: &chongqing_pedestrian ["Pedestrian Traffic light 1", "Pedestrian Traffic light 2", "Pedestrian Traffic light 3", "Pedestrian Traffic light 4"]
      E: *chongqing_pedestrian
      S: *chongqing_pedestrian
      W: *chongqing_pedestrian
    # Two vehicle lights only: the pedestrian phase inferred from the sample's crossings
    # (E and W crosswalks walk with light 1, N and S with light 2).
    Changchun:
      N: ["Vehicle Traffic light 2"]
      S: ["Vehicle Traffic light 2"]
      E: ["Vehicle Traffic light 1"]
      W: ["Vehicle Traffic light 1"]
