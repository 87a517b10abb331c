# SinD sample: evaluate Changchun and Chongqing (Tianjin holds only the three scenario tracks, so it
# has no history). Cross-validation (the acceptance protocol): --params=reachability.cv_folds=10
reachability:
  intersections: [Changchun, Chongqing]
  # + learned_centre: the physics box centred on a forecast (docs/calibration.md, "Learned centre")
  methods: [baseline, labeling, raw_clusters, transformer_clusters, learned_centre, physics]
