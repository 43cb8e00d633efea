# OpenCV ORB (no weights), binary descriptors matched with the Hamming distance.
name: orb
label: ORB
max_keypoints: ${oc.select:benchmark.max_keypoints,2048}
