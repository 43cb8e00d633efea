# The paper's KL plus w * (student probability mass on the mask), with training masks grown by train_dilate px.
mass_weight: 20.0
# linear: w * m; log: w * log(1 + m / mass_floor), whose push on the mask does not fade as m shrinks
mass_form: linear
mass_floor: 1.0e-3
train_dilate: 1
# w * variance of (student - teacher) logits over the unmasked pixels: the map off the mask stays the teacher's
preserve_weight: 0.0
# N: the term covers only the 5x5 neighbourhoods of the teacher's top-N keypoints off the mask; null/0: every pixel
preserve_keypoints: null
# w * hinge keeping each of the teacher's top-N keypoints off the mask the maximum of its 5x5 window, by a margin
peak_weight: 0.0
peak_keypoints: 128
peak_margin: 0.25
# Pull the student's dense descriptors towards the teacher's on unmasked pixels (DISK/ALIKED/XFeat; 0 = off).
descriptor_weight: 0.0
descriptor: cosine
# Cells per image the descriptor term is evaluated on, drawn at random among the unmasked ones at every step (an
# unbiased estimate of the mean over all of them; only the drawn cells get a gradient); null = every cell.
descriptor_samples: 1024
