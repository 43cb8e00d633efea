# Weightless classical teacher with descriptors: |det Hessian| logits (as teacher=hessian) and kornia's dense
# RootSIFT (16 px support) averaged onto a 1/2-resolution grid, the grid of the tiny_shared student.
name: classical_sift
response: hessian
sigma: 1.0
sharpness: 1.0
eps: 1.0e-6
descriptor_stride: 2
