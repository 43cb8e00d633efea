# Weightless classical teacher: |det Hessian| of the blurred grey image, logits = sharpness * log(r/max r + eps).
name: classical
response: hessian
sigma: 1.0
sharpness: 1.0
eps: 1.0e-6
