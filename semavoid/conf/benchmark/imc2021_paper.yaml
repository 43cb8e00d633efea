# IMC 2021 Phototourism as the paper's Table 4: every image pair of each scene (100 images: 4950 pairs), up to 8000
# keypoints per image, per-scene acc@10 (the paper's "mAA@10": fraction of pairs with error < 10 degrees) in
# acc@10/<scene>; acc@10 is the mean over the scenes. maa@t (IMC's mean over 1..t degrees) is reported beside it.
# root = the folder of the nine test scenes (british_museum, florence_cathedral_side, lincoln_memorial_statue,
# london_bridge, milan_cathedral, mount_rushmore, piazza_san_marco, sagrada_familia, st_pauls_cathedral), each
# <scene>/set_100/{images/, calibration/}. Table: semavoid-paper-table table=imc results=OUT.
defaults:
  - relpose
  - _self_

format: imc
imc_pairs: all
max_keypoints: 8000
thresholds: [1, 5, 10]
