# Structure-from-Motion maps of one image set by every compared method (docs/maps.md):
#   semavoid-eval +benchmark=sfm benchmark.source=synthetic 'compare=[demo_teacher,demo_teacher+SN,demo_student,sift]'
# source: synthetic -> the embedded courtyard (seed, views, queries, height, width; exact masks and poses)
#         folder    -> root = a map folder (images/, optional masks/ with `classes`, poses.txt, intrinsics.txt,
#                      queries.txt)
#         tum       -> root = a TUM RGB-D / Wild-SLAM sequence (rgb/ + groundtruth.txt, or `trajectory`), every
#                      tum_step-th frame mapped, `queries` frames between them held out; intrinsics [fx, fy, cx, cy]
defaults:
  # maps match with the ratio test (conf/matcher/mnn_ratio.yaml; matcher=mnn for the plain cross-check): the
  # benchmark is composed into the `benchmark` package, so the matcher group is named by its global package
  - override /matcher@_global_.matcher: mnn_ratio
  - _self_
name: sfm
source: synthetic
root: ""
seed: 0
views: 24
queries: 4
height: 144
width: 192
# samples per pixel side of the synthetic renderer (odd; 1 = one bilinear sample, which aliases the far walls)
supersample: 3
trajectory: ""
intrinsics: null
tum_step: 10
classes: {person: 1, car: 2}
avoid: [person]
# keypoints per image of every compared method (512 = 1.9% of a 192x144 view)
max_keypoints: 512
# mappings per method (COLMAP's incremental mapper is not deterministic): the table gives medians, ranges beside
runs: 3
# pose and localisation accuracy: [position in scene units (the courtyard: metres), rotation in degrees]
thresholds: [[0.25, 2], [0.5, 5], [5, 10]]
map:
  pairs: exhaustive
  window: 5
  pairs_file: ""
  camera_mode: auto
  mapper: incremental
  # COLMAP's options of the mapper, as pycolmap names them, e.g. {mapper: {init_min_tri_angle: 24}}
  mapper_options: null
  min_inliers: 15
  ransac_max_error: 4.0
  seed: 0
  # mappings of the database (seeds seed, seed + 1000, ...); the map is the one registering the most images,
  # then holding the most points
  attempts: 1
  overwrite: false
# map inversion (docs/maps.md): one attacker trained on the maps of other scenes made with attacker_features (the
# paper's fixed protocol), every run's map of every method reconstructed by it; the table reports the error on the
# avoided class over the error elsewhere (error_ratio: higher hides the class better) and the MAE inside / outside
inversion:
  enabled: true
  attacker_features: demo_teacher
  attacker_overrides: null
  # courtyards the attacker trains on (source=synthetic; never `seed`)
  train_seeds: [1, 2, 3, 4]
  # map folders of other scenes to train on instead (any source; needed for folder and tum)
  train_roots: []
  # mean (one descriptor per 3D point, InvSfM's maps) | observation
  mode: mean
  # observed | in_view
  visibility: observed
  max_points: null
  # append each point's RGB, as COLMAP stores it
  colour: true
  # [H, W] every view is inverted at (multiples of 2**depth)
  size: [72, 96]
  steps: 600
  batch_size: 4
  lr: 0.002
  base_channels: 16
  depth: 3
  seed: 0
  # the paper's person probe on the reconstructions: an ultralytics detection model (e.g. yolov8x.pt; "" = none)
  yolo_weights: ""
  yolo_confidence: 0.25
  yolo_device: cpu
  cpu_nms_fallback: false
