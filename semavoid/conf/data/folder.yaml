# Your own images with label PNGs (same stem) per split, e.g. masks a segmentation network wrote.
# data=folder data.train_images=DIR data.train_masks=DIR data.val_images=DIR data.val_masks=DIR
# data.classes='{person: 1}' data.avoid=[person]
_target_: semavoid.data.folder_datamodule
train_images: ???
train_masks: ???
val_images: ???
val_masks: ???
classes: {person: 1}
avoid: [person]
min_fraction: 0.0
dilate: 0
size: 256
batch_size: 8
num_workers: 0
seed: ${seed}
