# The paper's KL plus descriptor preservation: the student's dense descriptors are pulled towards the frozen
# teacher's (1 - cosine, on loss.descriptor_samples unmasked cells per image) on unmasked pixels, so a
# shared-backbone detector (DISK, ALIKED, XFeat) keeps matching. Everything else at the defaults of LossConfig.
descriptor_weight: 1.0
