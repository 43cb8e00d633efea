# Wild-SLAM (MoCap) as the paper's Table 5: pairs 30 frames apart with a camera baseline >= 0.10 m, 2000 keypoints,
# MRE / MTE (median errors) and acc@1/5/10 (the paper's "mAA") over the pooled pairs of every sequence, and per
# sequence (acc@10/<seq>, mre/<seq>...). One entry per sequence (TUM layout: <seq>/rgb/ + <seq>/groundtruth.txt;
# name defaults to <seq>; intrinsics [fx, fy, cx, cy] default to benchmark.intrinsics):
#   'benchmark.sequences=[{root: DATA/wild_slam/crowd/rgb, trajectory: DATA/wild_slam/crowd/groundtruth.txt,
#                          intrinsics: [fx, fy, cx, cy]}, {root: ..., trajectory: ...}]'
# Table: semavoid-paper-table table=wildslam results=OUT.
defaults:
  - relpose
  - _self_

format: trajectory
gap: 30
min_baseline: 0.10
max_keypoints: 2000
thresholds: [1, 5, 10]
