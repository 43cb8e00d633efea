# Fraction and count of the top-k keypoints that land on a class (Fig. 2 of the paper; semavoid-paper-table table=fig2 results=OUT).
# source: voc  -> root = VOC2012 folder with JPEGImages/ and SegmentationClass/ (the paper: 888 person images)
#         coco -> root = image folder (e.g. val2017), annotations = instances json
#         synthetic -> the demo's held-out test scenes (num_images, seed, size; no download)
name: avoidance
source: voc
root: ""
annotations: ""
classes: [person]
min_fraction: 0.01
ks: [1000, 2000, 5000, 10000, 20000]
max_images: null
num_images: 128
seed: 0
size: 128
max_keypoints: 20000
