# A shared-backbone tiny_shared detector (one encoder, a keypoint head, a 128-D descriptor head at 1/2) shipped in
# the package: keypoints fitted to the Hessian teacher, descriptors to dense SIFT (recipe fit_demo_shared_teacher).
name: tiny_shared
width: 16
descriptor_dim: 128
descriptor_stride: 2
weights: demo-shared-teacher
