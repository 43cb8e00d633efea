# OpenCV SIFT (no weights), top max_keypoints by detector response.
name: sift
label: SIFT
max_keypoints: ${oc.select:benchmark.max_keypoints,2048}
contrast_threshold: 0.01
