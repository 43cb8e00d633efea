# @package _global_
# What descriptor preservation is measured against: the whole network trained on the keypoint loss alone.
loss:
  descriptor_weight: 0.0
student:
  trainable: all
