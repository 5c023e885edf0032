# Defaults every preset starts from. Each key is documented in the README ("Configuration").
dataset:
  pose_source: official
  vertical_correction: null
preprocess:
  min_range: 1.5
  max_range: 80.0
