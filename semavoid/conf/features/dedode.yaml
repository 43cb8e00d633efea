# DeDoDe-L (the paper's teacher, kornia weights L-upright) with the DeDoDe-B descriptor (B-upright).
# Needs the weights in the torch hub cache (downloaded on first use); device=cuda on a GPU.
name: detector
label: DeDoDe
detector: {name: dedode_l, weights: L-upright}
descriptor: {name: dedode, weights: B-upright}
max_keypoints: ${oc.select:benchmark.max_keypoints,2048}
nms: 3
device: cpu
