# Privacy audit: an InvSfM-style U-Net is trained to invert each method's sparse features (descriptor at each
# keypoint pixel, zeros elsewhere) on attack images, then reconstructs audited images it never saw. Reported per
# budget: PSNR/SSIM/MAE inside vs outside the class masks, error ratio (MAE in / MAE out; higher = the class is
# hidden better), and the fraction of keypoints and of descriptor "ink" inside the masks.
# source: synthetic -> the demo's scenes (attack on the train split, audit on the test split)
#         folder    -> attack_images (any photos), audit_images + audit_masks (label PNGs, mask_values)
name: privacy
source: synthetic
num_attack: 256
num_audit: 32
seed: 0
size: 96
classes: [person]
attack_images: ""
audit_images: ""
audit_masks: ""
mask_values: {person: 255}
# the paper's thresholds (IMC 2021): LKT = 0.27% of the pixels, HKT = 1.07%
budgets: {lkt: 0.0027, hkt: 0.0107}
steps: 400
batch_size: 8
lr: 0.002
base_channels: 16
depth: 3
with_score: false
reuse_attack: true
grid_images: 4
# optional: [yolo] with yolo_weights=<ultralytics detection weights> (person precision/recall, the paper's Table 4)
probes: []
yolo_weights: ""
max_keypoints: 200000
# where the attack trains (cpu, gpu, auto)
accelerator: cpu
