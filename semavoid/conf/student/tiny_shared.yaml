# A small shared-backbone CNN (keypoint and descriptor heads on one encoder) from scratch
# (detector.trunk_weights=demo-teacher starts the encoder and keypoint head from the demo's TinyCNN teacher).
init: scratch
detector:
  name: tiny_shared
  width: 16
  descriptor_dim: 128
  descriptor_stride: 2
  trunk_weights: null
