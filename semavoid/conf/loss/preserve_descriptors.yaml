# The paper's KL plus descriptor preservation: the student's dense descriptors are pulled towards the frozen
# teacher's (1 - cosine) on unmasked pixels, so a shared-backbone detector (DISK, ALIKED, XFeat) keeps matching.
mass_weight: 0.0
mass_form: linear
mass_floor: 1.0e-3
train_dilate: 0
# w * variance of (student - teacher) logits over the unmasked pixels: the map off the mask stays the teacher's
preserve_weight: 0.0
# N: the term covers only the 5x5 neighbourhoods of the teacher's top-N keypoints off the mask; null/0: every pixel
preserve_keypoints: null
# w * hinge keeping each of the teacher's top-N keypoints off the mask the maximum of its 5x5 window, by a margin
peak_weight: 0.0
peak_keypoints: 128
peak_margin: 0.25
nonfinite_teacher: skip_step
max_skips_in_a_row: 100
descriptor_weight: 1.0
descriptor: cosine
# Cells per image the descriptor term is evaluated on, drawn at random among the unmasked ones at every step (an
# unbiased estimate of the mean over all of them; only the drawn cells get a gradient); null = every cell.
descriptor_samples: 1024
