"""The paper's tables: its numbers as data (one dict per table, copied from the paper) and each table's layout, with
every cell naming the semavoid result key that corresponds to it (rendered by :mod:`semavoid.eval.paper.report`).

The paper's "mAA@t" of Tables 4 and 5 is semavoid's ``acc@t`` (the fraction of pairs below t degrees), not IMC's
mean over thresholds (``maa@t``): the paper's Wild-SLAM values are inconsistent with a mean over 1..t.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = [
    "FIG2_AVOIDANCE", "TABLE1_YOLO", "TABLE2_REID", "TABLE3_HPATCHES", "TABLE4_IMC", "TABLE5_WILDSLAM", "IMC_SCENES",
    "ANY", "Cell", "PaperTable", "PAPER_TABLES", "TABLE_ALIASES",
]  # fmt: skip

# --- the paper's numbers ---------------------------------------------------------------------------------------

# Fig. 2 is a plot: what its text states, in % of keypoints on people (and their count) over 1,000..20,000 keypoints
FIG2_AVOIDANCE: dict[str, dict[str, str]] = {
    "on_person_percent": {"DeDoDe": "> 5x Misanthrope", "Misanthrope": "2-3", "Misanthrope_s": "above Misanthrope"},
    "on_person_count": {"1000": "~30", "20000": "~600"},  # Misanthrope
}

# Table 1: YOLOv8 person precision / recall [%] on PRW reconstructions
TABLE1_YOLO: dict[str, dict[str, float]] = {
    "Precision": {"Original": 59.75, "DeDoDe LKT": 47.98, "Misanthrope LKT": 8.86, "DeDoDe HKT": 57.98,
                  "Misanthrope HKT": 47.28},
    "Recall": {"Original": 93.41, "DeDoDe LKT": 63.44, "Misanthrope LKT": 2.74, "DeDoDe HKT": 72.29,
               "Misanthrope HKT": 58.68},
}  # fmt: skip

# Table 2: OSNet re-identification on PRW, (R@1, R@5, R@10) [%] per box source and budget
TABLE2_REID: dict[str, dict[str, tuple[float, float, float]]] = {
    "Original": {"GT LKT": (61.89, 75.26, 80.31), "GT HKT": (61.89, 75.26, 80.31),
                 "YOLO LKT": (54.35, 72.24, 77.20), "YOLO HKT": (54.35, 72.24, 77.20)},
    "DeDoDe": {"GT LKT": (28.25, 45.75, 54.06), "GT HKT": (54.21, 71.56, 77.44),
               "YOLO LKT": (14.75, 33.12, 43.43), "YOLO HKT": (38.81, 62.60, 70.60)},
    "Misanthrope": {"GT LKT": (1.94, 5.59, 8.70), "GT HKT": (12.69, 27.47, 36.02),
                    "YOLO LKT": (1.04, 2.43, 3.70), "YOLO HKT": (6.91, 17.01, 24.02)},
    "DeDoDe+SN": {"GT LKT": (2.77, 6.27, 8.51), "GT HKT": (5.35, 9.58, 12.49),
                  "YOLO LKT": (0.83, 2.10, 2.98), "YOLO HKT": (1.71, 3.52, 4.49)},
    "Misanthrope_s": {"GT LKT": (6.27, 12.54, 17.21), "GT HKT": (25.13, 41.47, 48.27),
                      "YOLO LKT": (2.68, 8.29, 10.73), "YOLO HKT": (14.01, 27.93, 36.57)},
}  # fmt: skip

# Table 3: HPatches (MMA@1, @3, @5, MHA@1, @3, @5) [%]
TABLE3_HPATCHES: dict[str, tuple[float, ...]] = {
    "ALIKED": (44.03, 74.88, 82.71, 52.93, 84.14, 90.00),
    "DISK": (38.09, 76.82, 84.47, 50.69, 80.34, 88.28),
    "DeDoDe": (33.49, 73.69, 83.24, 56.90, 83.97, 90.00),
    "SuperPoint": (25.83, 61.02, 72.14, 50.69, 81.55, 89.14),
    "XFeat": (19.89, 56.56, 71.13, 47.07, 81.72, 89.83),
    "Misanthrope": (33.17, 73.05, 82.64, 54.31, 81.72, 88.79),
    "Misanthrope_s": (33.84, 73.49, 82.91, 55.86, 82.07, 89.83),
}

# Table 4: IMC 2021 Phototourism test scenes, the paper's "mAA@10" (acc@10) per scene [%], then the average rank
IMC_SCENES: tuple[str, ...] = (
    "british_museum", "florence_cathedral_side", "lincoln_memorial_statue", "london_bridge", "milan_cathedral",
    "mount_rushmore", "piazza_san_marco", "sagrada_familia", "st_pauls_cathedral",
)  # fmt: skip
TABLE4_IMC: dict[str, tuple[float | None, ...]] = {
    "ALIKED": (72.69, 71.24, 82.87, 50.79, 82.24, 37.47, 57.73, 75.86, 78.83, 2.78),
    "DISK": (68.53, 71.07, 78.46, 48.22, 81.37, 43.03, 56.38, 74.83, 74.53, 3.56),
    "DeDoDe": (82.36, 77.87, 84.14, 52.59, 87.11, 33.47, 63.21, 81.31, 88.87, 2.00),
    "SuperPoint": (54.24, 53.73, 72.48, 37.74, 58.00, 26.34, 34.34, 61.74, 53.54, 5.56),
    "XFeat": (61.52, 61.46, 71.27, 40.09, 63.39, 23.39, 47.29, 56.04, 63.62, 5.22),
    "Misanthrope": (83.25, 78.08, 67.35, 53.00, 87.41, 28.18, 64.13, 81.62, 89.01, 1.89),
    "Misanthrope_s": (83.39, 78.39, 75.54, 53.41, 87.07, 29.78, 64.45, 81.27, 89.15, None),  # not ranked
}

# Table 5: Wild-SLAM (MRE [deg], MTE [deg], "mAA"@1, @5, @10 [%] = acc@t)
TABLE5_WILDSLAM: dict[str, tuple[float, ...]] = {
    "ALIKED": (0.43, 1.39, 35.02, 85.95, 93.14),
    "DeDoDe": (0.43, 1.38, 35.31, 83.12, 88.98),
    "DISK": (0.45, 1.56, 31.65, 83.12, 91.91),
    "SuperPoint": (0.43, 1.53, 31.34, 86.20, 93.94),
    "XFeat": (0.46, 1.82, 27.85, 79.97, 88.99),
    "Misanthrope": (0.42, 1.21, 39.94, 87.21, 91.45),
    "Misanthrope_s": (0.41, 1.18, 41.01, 87.85, 91.70),
}

# --- layouts ---------------------------------------------------------------------------------------------------

ANY = ""  # a cell read from any method that has the key (the probes' results on the original images)
BUDGETS = {"LKT": "lkt", "HKT": "hkt"}  # the paper's keypoint thresholds -> privacy budget names


@dataclass(frozen=True)
class Cell:
    """One cell of a paper table: the paper's value and the semavoid key beside it.

    Attributes:
        paper: the paper's number (or its words where the paper gives none); None = no value in the paper.
        method: the paper's name of the method whose results hold ``key``; :data:`ANY` = the first that has it.
        key: the results.json key.
        scale: multiplies the semavoid value (100 for fractions shown in %).
    """

    paper: float | str | None
    method: str
    key: str
    scale: float = 100.0


@dataclass(frozen=True)
class PaperTable:
    """A paper table: ``columns`` headers, ``rows`` of ``(label, cells)``, the benchmark whose results fill it."""

    title: str
    benchmark: str
    row_header: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, tuple[Cell, ...]], ...]
    notes: tuple[str, ...] = ()
    ranked: tuple[str, ...] = field(default=())  # Table 4: the methods its average rank is taken over
    preset: str = ""  # the semavoid-eval benchmark config that makes its results (default: ``benchmark``)


def _fig2() -> list[PaperTable]:
    ks = (1000, 2000, 5000, 10000, 20000)
    text, count = FIG2_AVOIDANCE["on_person_percent"], FIG2_AVOIDANCE["on_person_count"]
    methods = ("DeDoDe", "Misanthrope", "Misanthrope_s")
    rows = tuple(
        (
            str(k),
            tuple(Cell(text[m], m, f"on_mask@{k}") for m in methods)
            + (Cell(count.get(str(k)), "Misanthrope", f"count_on_mask@{k}", 1.0),),
        )
        for k in ks
    )
    cols = tuple(f"{m} on person [%]" for m in methods) + ("Misanthrope on person [count]",)
    notes = ("Fig. 2 is a plot; the paper column is what its text states (2% to 3% for Misanthrope over 1,000 to "
             "20,000 keypoints, a more than fivefold reduction from DeDoDe).",)  # fmt: skip
    return [PaperTable("Fig. 2: keypoints on person-labelled pixels, PascalVOC2012", "avoidance", "keypoints", cols,
                       rows, notes)]  # fmt: skip


def _table1() -> list[PaperTable]:
    cols = ("Original", "DeDoDe LKT", "Misanthrope LKT", "DeDoDe HKT", "Misanthrope HKT")
    rows = []
    for metric, values in TABLE1_YOLO.items():
        cells = []
        for col in cols:
            method, _, budget = col.partition(" ")
            what = "original" if col == "Original" else "inversion"
            key = f"yolo_{metric.lower()}_{what}@{BUDGETS.get(budget, 'lkt')}"
            cells.append(Cell(values[col], ANY if col == "Original" else method, key))
        rows.append((metric, tuple(cells)))
    return [PaperTable("Table 1: YOLOv8 person detection on PRW reconstructions [%]", "privacy", "Metric", cols,
                       tuple(rows))]  # fmt: skip


def _table2() -> list[PaperTable]:
    tables = []
    for boxes, name in (("GT", "GT bounding boxes"), ("YOLO", "YOLO bounding boxes")):
        cols = tuple(f"{b} R@{r}" for b in BUDGETS for r in (1, 5, 10))
        rows = []
        for method, groups in TABLE2_REID.items():
            what, src = ("original", ANY) if method == "Original" else ("inversion", method)
            cells = tuple(
                Cell(groups[f"{boxes} {b}"][i], src, f"reid_{boxes.lower()}_rank{r}_{what}@{budget}", 1.0)
                for b, budget in BUDGETS.items()
                for i, r in enumerate((1, 5, 10))
            )
            rows.append((method, cells))
        tables.append(PaperTable(f"Table 2: OSNet re-identification on PRW reconstructions, {name} [%]", "privacy",
                                 "Method", cols, tuple(rows)))  # fmt: skip
    return tables


def _table3() -> list[PaperTable]:
    keys = ("mma@1", "mma@3", "mma@5", "mha@1", "mha@3", "mha@5")
    cols = ("MMA 1px", "MMA 3px", "MMA 5px", "MHA 1px", "MHA 3px", "MHA 5px")
    rows = tuple((m, tuple(Cell(v, m, k) for v, k in zip(vals, keys))) for m, vals in TABLE3_HPATCHES.items())
    notes = ("The paper's MHA values are multiples of 1/580: all 116 sequences x 5 pairs (benchmark.sequences=all).",)
    return [PaperTable("Table 3: HPatches [%]", "hpatches", "Method", cols, rows, notes)]


def _table4() -> list[PaperTable]:
    keys = tuple(f"acc@10/{s}" for s in IMC_SCENES) + ("avg_rank",)
    cols = tuple(str(i) for i in range(1, 10)) + ("Avg. Rank",)
    rows = tuple(
        (m, tuple(Cell(v, m, k, 1.0 if k == "avg_rank" else 100.0) for v, k in zip(vals, keys)))
        for m, vals in TABLE4_IMC.items()
    )
    scenes = ", ".join(f"{i} {s}" for i, s in enumerate(IMC_SCENES, 1))
    notes = (f"Scenes: {scenes}.",
             "The paper's mAA@10 is semavoid's acc@10/<scene>: the fraction of pairs with an error below 10 degrees "
             "(every pair, 8000 keypoints: +benchmark=imc2021_paper); maa@10 (IMC's mean over 1..10) is in "
             "results.json beside it.",
             "Avg. Rank: the mean over scenes of each method's rank among the ranked methods present "
             "(Misanthrope_s excluded, as in the paper).")  # fmt: skip
    ranked = tuple(m for m, vals in TABLE4_IMC.items() if vals[-1] is not None)
    return [PaperTable("Table 4: IMC 2021 Phototourism, acc@10 per scene [%]", "relpose", "Scene", cols, rows, notes,
                       ranked, "imc2021_paper")]  # fmt: skip


def _table5() -> list[PaperTable]:
    keys = (("mre", 1.0), ("mte", 1.0), ("acc@1", 100.0), ("acc@5", 100.0), ("acc@10", 100.0))
    cols = ("MRE [deg]", "MTE [deg]", "mAA@1 [%]", "mAA@5 [%]", "mAA@10 [%]")
    rows = tuple((m, tuple(Cell(v, m, k, s) for v, (k, s) in zip(vals, keys))) for m, vals in TABLE5_WILDSLAM.items())
    notes = ("The paper's mAA@t is semavoid's acc@t over the pooled pairs of every sequence (+benchmark=wildslam); "
             "per sequence in acc@t/<sequence>, IMC's mean over thresholds in maa@t.",)  # fmt: skip
    return [PaperTable("Table 5: Wild-SLAM relative pose", "relpose", "Method", cols, rows, notes, preset="wildslam")]


PAPER_TABLES = {
    "fig2": _fig2(),
    "table1": _table1(),
    "table2": _table2(),
    "table3": _table3(),
    "table4": _table4(),
    "table5": _table5(),
}
TABLE_ALIASES = {"avoidance": "fig2", "yolo": "table1", "reid": "table2", "hpatches": "table3", "imc": "table4",
                 "wildslam": "table5"}  # fmt: skip
