# The paper's KL plus w * (student probability mass on the mask), with training masks grown by train_dilate px.
mass_weight: 20.0
train_dilate: 1
