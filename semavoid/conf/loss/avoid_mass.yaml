# The paper's KL plus w * (student probability mass on the mask), with training masks grown by train_dilate px.
# Everything else at the defaults of LossConfig (semavoid/config/sections.py).
mass_weight: 20.0
train_dilate: 1
