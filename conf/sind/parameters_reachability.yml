# SinD sample: evaluate Changchun and Chongqing (Tianjin holds only the three scenario tracks, so it
# has no history). Cross-validation (the acceptance protocol): --params=reachability.cv_folds=10
reachability:
  intersections: [Changchun, Chongqing]
