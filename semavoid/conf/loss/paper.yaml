# Exactly the paper's loss: KL(masked-renormalised teacher || student), no extra terms.
mass_weight: 0.0
train_dilate: 0
