# Relative pose from two views: mutual-NN matches -> essential matrix (benchmark.estimator, default OpenCV
# USAC_MAGSAC on normalised coordinates) -> recoverPose. Error of a pair = max(rotation angle error, translation
# direction angle error, sign-invariant) in degrees; a failed estimate is infinitely wrong. acc@t = fraction of
# pairs with error < t degrees (what the paper calls "mAA@t"); maa@t = mean of acc@1..acc@t (IMC 2021's mAA), for
# integer t.
# format: imc        -> root/<scene>/set_100/{images/, calibration/calibration_<stem>.h5, new-vis-pairs/keys-th-0.1.npy}
#         pairs      -> pairs_file (SuperGlue/LoFTR text format: name0 name1 rot0 rot1 K0(9) K1(9) T_0to1(16)), images
#         trajectory -> root (frames, sorted by name), trajectory (TUM camera-to-world), intrinsics [fx, fy, cx, cy];
#                       pairs `gap` frames apart with a baseline >= min_baseline (Wild-SLAM: 30 frames, 0.10 m);
#                       several sequences: sequences=[{root, trajectory, intrinsics, name}, ...] (root unset)
# Grouped formats (imc scenes, trajectory sequences) add <key>/<group> and <key>/pooled (all pairs); the keys without
# "/" are the mean over scenes for imc (IMC's convention) and the pooled value for trajectories.
# Presets: +benchmark=imc2021_paper (the paper's Table 4), +benchmark=wildslam (Table 5).
name: relpose
format: imc
root: ""
scenes: null
pairs_file: ""
images: ""
trajectory: ""
sequences: []
intrinsics: null
gap: 30
min_baseline: 0.10
max_pairs: null
# the robust estimator of the essential matrix: opencv (USAC_MAGSAC = MAGSAC++ on normalised coordinates, then
# recoverPose; every documented figure) | poselib | pycolmap (LO-RANSAC; pip install "semavoid[geometry]").
# The threshold is in pixels for each, read its own way: compare estimators at their own tuned thresholds.
estimator: opencv
ransac_threshold: 1.0
ransac_confidence: 0.99999
ransac_max_iters: 10000
thresholds: [1, 5, 10]
# 2000 as the paper on Wild-SLAM; the IMC protocol uses 8000 (benchmark.max_keypoints=8000)
max_keypoints: 2000
# imc: covisible = the pairs of keys-th-0.1.npy (IMC-2021's scored pairs); all = every image pair of a scene
imc_pairs: covisible
