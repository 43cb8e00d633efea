# Self-distillation (the paper): the student is the teacher's architecture, initialised with its weights
# (init: teacher, the default). trainable: all (default) | detection_head (train only the keypoint head; the shared
# backbone and the descriptors stay bit-identical).
detector: ${teacher}
