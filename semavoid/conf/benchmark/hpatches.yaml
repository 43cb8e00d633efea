# HPatches sequences (https://github.com/hpatches/hpatches-dataset, hpatches-sequences-release.tar.gz):
# root/<seq>/1.ppm..6.ppm and root/<seq>/H_1_2..H_1_6. Pairs (1, k), k = 2..6, at full resolution (never resized).
# MMA@t: fraction of mutual-NN matches with reprojection error <= t px under the GT homography, mean over pairs.
# MHA@t: fraction of pairs whose estimated homography (benchmark.estimator, USAC_MAGSAC by default) maps the 4
# corners within t px (mean corner error <= t).
# Both inclusive, as ALIKE's / D2-Net's HPatches code.
name: hpatches
root: ""
# all: every sequence folder under root (the full release: 116 = 57 i_ + 59 v_, as the paper's Table 3: its MHA
# values are multiples of 1/580 = 116 sequences x 5 pairs); d2net108: those less the 8 high-resolution sequences
# D2-Net removes (i_contruction, i_crownnight, i_dc, i_pencils, i_whitebuilding, v_artisans, v_astronautis,
# v_talent), the 108 of D2-Net / ALIKE; or a list of names. `exclude` drops names from all / d2net108.
sequences: all
exclude: []
thresholds: [1, 3, 5]
# the robust estimator of MHA's homography: opencv (cv2.findHomography(method=USAC_MAGSAC), the paper's and every
# documented figure) | poselib | pycolmap (LO-RANSAC; pip install "semavoid[geometry]"). The magsac_* keys are its
# reprojection threshold (px), confidence and iterations whichever estimator runs.
estimator: opencv
magsac_threshold: 3.0
magsac_confidence: 0.9999
magsac_max_iters: 10000
# budget of every feature method here: benchmark.max_keypoints=N (also in compare), or features.max_keypoints=N
# (the paper's Table 3 beside a compare run: semavoid-paper-table table=hpatches results=OUT)
max_keypoints: 5000
