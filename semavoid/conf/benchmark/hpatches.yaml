# HPatches sequences (https://github.com/hpatches/hpatches-dataset, hpatches-sequences-release.tar.gz):
# root/<seq>/1.ppm..6.ppm and root/<seq>/H_1_2..H_1_6. Pairs (1, k), k = 2..6, at full resolution (never resized).
# MMA@t: fraction of mutual-NN matches with reprojection error < t px under the GT homography, mean over pairs.
# MHA@t: fraction of pairs whose USAC_MAGSAC homography maps the 4 corners within t px (mean corner error).
name: hpatches
root: ""
# The 108 sequences left after removing the 8 with images larger than 1600x1200 (D2-Net): 52 i_ + 56 v_.
# null evaluates every sequence folder under root except those in `exclude`.
sequences: [
    i_ajuntament, i_autannes, i_bologna, i_books, i_boutique, i_bridger,
    i_brooklyn, i_castle, i_chestnuts, i_crownday, i_dome, i_duda,
    i_fenis, i_fog, i_fruits, i_gonnenberg, i_greenhouse, i_greentea,
    i_indiana, i_kions, i_ktirio, i_kurhaus, i_leuven, i_lionday,
    i_lionnight, i_londonbridge, i_melon, i_miniature, i_nescafe, i_nijmegen,
    i_nuts, i_objects, i_parking, i_partyfood, i_pinard, i_pool,
    i_porta, i_resort, i_salon, i_santuario, i_school, i_ski,
    i_smurf, i_steps, i_table, i_tools, i_toy, i_troulos,
    i_veggies, i_village, i_yellowtent, i_zion,
    v_abstract, v_adam, v_apprentices, v_azzola, v_bark, v_bees,
    v_beyus, v_bip, v_bird, v_birdwoman, v_blueprint, v_boat,
    v_bricks, v_busstop, v_calder, v_cartooncity, v_charing, v_churchill,
    v_circus, v_coffeehouse, v_colors, v_courses, v_dirtywall, v_dogman,
    v_eastsouth, v_feast, v_fest, v_gardens, v_grace, v_graffiti,
    v_home, v_laptop, v_london, v_machines, v_man, v_maskedman,
    v_pomegranate, v_posters, v_samples, v_soldiers, v_strand, v_sunseason,
    v_tabletop, v_tempera, v_there, v_underground, v_vitro, v_wall,
    v_wapping, v_war, v_weapons, v_woman, v_wormhole, v_wounded,
    v_yard, v_yuri,
]
exclude: [i_contruction, i_crownnight, i_dc, i_pencils, i_whitebuilding, v_artisans, v_astronautis, v_talent]
thresholds: [1, 3, 5]
# USAC_MAGSAC (passed to cv2.findHomography by keyword)
magsac_threshold: 3.0
magsac_confidence: 0.9999
magsac_max_iters: 10000
# budget of every feature method here: benchmark.max_keypoints=N (also in compare), or features.max_keypoints=N
max_keypoints: 5000
