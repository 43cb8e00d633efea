# The embedded synthetic scenes (no download): person-like and car-like objects on corner-rich clutter.
_target_: semavoid.data.synthetic_datamodule
avoid: [person]
dilate: 0
size: 128
num_train: 4000
num_val: 128
num_test: 128
seed: ${seed}
batch_size: 8
num_workers: 0
clutter: 10
objects: [2, 4]
scale: [0.3, 0.55]
classes: [person, car]
