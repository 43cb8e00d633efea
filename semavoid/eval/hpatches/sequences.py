"""The sequences of the HPatches release and the named subsets a ``hpatches`` run can evaluate."""

from __future__ import annotations

__all__ = ["HPATCHES_SEQUENCES", "D2NET_EXCLUDED", "SEQUENCE_SETS"]

# fmt: off
# the 116 sequence folders of hpatches-sequences-release (57 illumination i_, 59 viewpoint v_)
HPATCHES_SEQUENCES: tuple[str, ...] = (
    "i_ajuntament", "i_autannes", "i_bologna", "i_books", "i_boutique", "i_bridger", "i_brooklyn",
    "i_castle", "i_chestnuts", "i_contruction", "i_crownday", "i_crownnight", "i_dc", "i_dome", "i_duda",
    "i_fenis", "i_fog", "i_fruits", "i_gonnenberg", "i_greenhouse", "i_greentea", "i_indiana", "i_kions",
    "i_ktirio", "i_kurhaus", "i_leuven", "i_lionday", "i_lionnight", "i_londonbridge", "i_melon",
    "i_miniature", "i_nescafe", "i_nijmegen", "i_nuts", "i_objects", "i_parking", "i_partyfood",
    "i_pencils", "i_pinard", "i_pool", "i_porta", "i_resort", "i_salon", "i_santuario", "i_school",
    "i_ski", "i_smurf", "i_steps", "i_table", "i_tools", "i_toy", "i_troulos", "i_veggies", "i_village",
    "i_whitebuilding", "i_yellowtent", "i_zion", "v_abstract", "v_adam", "v_apprentices", "v_artisans",
    "v_astronautis", "v_azzola", "v_bark", "v_bees", "v_beyus", "v_bip", "v_bird", "v_birdwoman",
    "v_blueprint", "v_boat", "v_bricks", "v_busstop", "v_calder", "v_cartooncity", "v_charing",
    "v_churchill", "v_circus", "v_coffeehouse", "v_colors", "v_courses", "v_dirtywall", "v_dogman",
    "v_eastsouth", "v_feast", "v_fest", "v_gardens", "v_grace", "v_graffiti", "v_home", "v_laptop",
    "v_london", "v_machines", "v_man", "v_maskedman", "v_pomegranate", "v_posters", "v_samples",
    "v_soldiers", "v_strand", "v_sunseason", "v_tabletop", "v_talent", "v_tempera", "v_there",
    "v_underground", "v_vitro", "v_wall", "v_wapping", "v_war", "v_weapons", "v_woman", "v_wormhole",
    "v_wounded", "v_yard", "v_yuri",
)
# fmt: on

# the 8 sequences with images larger than 1600 x 1200 that D2-Net's HPatches protocol removes (and ALIKE, LoFTR and
# others after it): the remaining 108 are 52 i_ + 56 v_
D2NET_EXCLUDED: tuple[str, ...] = (
    "i_contruction", "i_crownnight", "i_dc", "i_pencils", "i_whitebuilding", "v_artisans", "v_astronautis", "v_talent",
)  # fmt: skip

# benchmark.sequences by name: the names dropped from the folders present, and how many the full release leaves
SEQUENCE_SETS: dict[str, tuple[tuple[str, ...], int]] = {
    "all": ((), len(HPATCHES_SEQUENCES)),
    "d2net108": (D2NET_EXCLUDED, len(HPATCHES_SEQUENCES) - len(D2NET_EXCLUDED)),
}
