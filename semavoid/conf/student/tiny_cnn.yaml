# A small CNN from scratch (any teacher).
init: scratch
detector:
  name: tiny_cnn
  width: 16
