# semavoid-map: a COLMAP map of a folder of images with any feature method of semavoid-eval.
# semavoid-map images=DIR features=demo_student output=OUT
# images: a folder of images, or a map folder (images/, optional masks/, poses.txt, intrinsics.txt, queries.txt:
#         docs/maps.md); features: a conf/features method (demo_teacher, demo_student, dedode, misanthrope, disk,
#         sift, ...); sn=true applies the semantic filter below (the "+SN" baseline).
defaults:
  - features: null  # required: features=NAME (checked by semavoid-map; null lets --help compose)
  - matcher: mnn_ratio
  - semantic_filter: gt
  - _self_

images: ???
sn: false
output: ${hydra:runtime.output_dir}
# the budget of every image (1-3% of the pixels suits a map)
max_keypoints: 2048
# classes of the masks/ label PNGs (pixel values) and the ones counted as "on the class"
classes: {person: 1, car: 2}
avoid: [person]
map:
  # exhaustive | sequential (each image with the next `window`: video frames) | file (hloc pairs, pairs_file)
  pairs: exhaustive
  window: 5
  pairs_file: ""
  # auto (by size and EXIF) | single | per_folder | per_image
  camera_mode: auto
  # incremental | global (where the installed pycolmap has GLOMAP)
  mapper: incremental
  # COLMAP's options of the mapper, as pycolmap names them, e.g. {mapper: {init_min_tri_angle: 24}}
  mapper_options: null
  min_inliers: 15
  ransac_max_error: 4.0
  seed: 0
  # mappings of the database (seeds seed, seed + 1000, ...); the map is the one registering the most images,
  # then holding the most points
  attempts: 1
  # replace a finished map in `output`; an interrupted run resumes from its features.h5 and matches.h5
  overwrite: false
# pose accuracy against poses.txt: (position in scene units, rotation in degrees) pairs
thresholds: [[0.25, 2], [0.5, 5], [5, 10]]

hydra:
  run:
    dir: outputs/map/${now:%Y-%m-%d_%H-%M-%S}
