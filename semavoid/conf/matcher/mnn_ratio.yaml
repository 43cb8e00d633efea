# Mutual nearest neighbours with Lowe's ratio test at 0.9, in both directions: the matcher of maps (semavoid-map,
# +benchmark=sfm). Dense detectors put keypoints a pixel or two apart with nearly equal descriptors; the plain
# cross-check then often pairs a keypoint with its neighbour's match, an error of 2-4 px that mapping keeps.
name: mnn
ratio: 0.9
