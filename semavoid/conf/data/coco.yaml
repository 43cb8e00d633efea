# COCO 2017 (the Misanthrope recipe): images with at least min_fraction of avoided pixels, person masked.
# Images: train2017.zip / val2017.zip; annotations: annotations_trainval2017.zip (https://cocodataset.org/#download).
_target_: semavoid.data.coco_datamodule
root: ${oc.env:COCO_ROOT,/data/coco}/train2017
annotations: ${oc.env:COCO_ROOT,/data/coco}/annotations/instances_train2017.json
val_root: ${oc.env:COCO_ROOT,/data/coco}/val2017
val_annotations: ${oc.env:COCO_ROOT,/data/coco}/annotations/instances_val2017.json
avoid: [person]
min_fraction: 0.01
dilate: 0
size: 512
batch_size: 14
num_workers: 4
seed: ${seed}
num_test: null
cache_dir: null
include_crowd: true
size_multiple: 8
