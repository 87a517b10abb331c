# The predictor's answers (docs/predict.md): every answer is calibrated to `level` unless the
# caller names another (or `none`: raw sets); the default method is the one with the smallest
# calibrated mean area at `level` on the run's train + validation tracks (inner CV by track).
predict:
  level: 0.95        # one of calibration.levels
  inner_folds: 3     # folds by track of the inner cross-validation choosing the default method
