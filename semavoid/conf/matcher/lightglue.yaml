# kornia's LightGlue with the weights trained for the compared local feature.
name: lightglue
# Which weights (kornia's names): aliked | dedodeb | dedodeg | disk | raco-aliked | superpoint | xfeat.
# null: the compared method's (`lightglue: NAME` in its features config, else DISK/ALIKED/XFeat -> their own,
# DeDoDe B/G descriptors -> dedodeb/dedodeg, a detector with its own descriptors -> that detector's).
features: null
# null: kornia's pretrained file, read from the torch hub cache (downloaded on first use); or a local file in the
# official key layout (cvg/LightGlue's releases).
weights: null
filter_threshold: 0.1
# -1: every layer and every point (no early stopping, no pruning), as glue-factory evaluates; null: kornia's value
# for the weights (0.95 / 0.99, faster).
depth_confidence: -1
width_confidence: -1
device: cpu
