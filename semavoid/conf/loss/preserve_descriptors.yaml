# The paper's KL plus descriptor preservation: the student's dense descriptors are pulled towards the frozen
# teacher's (1 - cosine) on unmasked pixels, so a shared-backbone detector (DISK, ALIKED, XFeat) keeps matching.
mass_weight: 0.0
mass_form: linear
mass_floor: 1.0e-3
train_dilate: 0
nonfinite_teacher: skip_step
max_skips_in_a_row: 100
descriptor_weight: 1.0
descriptor: cosine
# Cells per image the descriptor term is evaluated on, drawn at random among the unmasked ones at every step (an
# unbiased estimate of the mean over all of them; only the drawn cells get a gradient); null = every cell.
descriptor_samples: 1024
