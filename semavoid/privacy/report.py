"""The privacy benchmark's probes on one version of the audited images, its markdown report and what its results
record of the attack protocol."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .config import PrivacyConfig, ProbeConfig
from .probes import YoloPersons, person_detection_probe
from .reid_probe import ReidProbe

__all__ = ["ORACLE_NOTE", "describe", "protocol", "run_probes", "write_report"]

ORACLE_NOTE = (
    "the benchmark's ground-truth class masks (semantic_filter=gt), an ORACLE segmentation network, not the paper's "
    "YOLOv8-seg (semantic_filter=paper)"
)


def run_probes(
    conf: ProbeConfig, images: list, records: list[dict], yolo: YoloPersons | None, reid: ReidProbe | None, what: str
) -> dict[str, float]:
    """The optional probes on one version (``original`` or ``inversion``) of the audited images."""
    out = {}
    if yolo is not None and "yolo" in conf.probes:
        gt = [r["boxes"] for r in records] if all("boxes" in r for r in records) else None  # PRW's own boxes
        for k, v in person_detection_probe(images, [r["mask"] for r in records], yolo, gt).items():
            out[f"yolo_{k}_{what}"] = v
    for boxes in conf.reid.boxes if reid is not None else ():
        for k, v in reid.evaluate(images, records, boxes).items():
            out[f"reid_{boxes}_{k}_{what}"] = v
    return out


def describe(conf: PrivacyConfig) -> dict[str, Any]:
    """What ``results.json``'s info records of the attack protocol and its training."""
    out: dict[str, Any] = {"attack": conf.attack}
    if conf.attack == "fixed":
        out["attacker_features"] = conf.attacker_label
        out["attacker_budgets"] = conf.attacker_budgets
    out["attack_training"] = {"steps": conf.steps, "batch_size": conf.batch_size, "lr": conf.lr, "size": conf.size}
    return out


def protocol(conf: PrivacyConfig) -> str:
    """One sentence on the attack protocol and its training, for the report's header."""
    if conf.attack == "fixed":
        scope = "one attacker for every budget" if conf.attacker_budgets == "all" else "one attacker per budget"
        who = f"fixed, {scope}, trained on {conf.attacker_label} features and applied to every method"
    else:
        who = "adaptive, one attacker per budget trained on this method's own features"
    net = f"U-Net width {conf.base_channels}, depth {conf.depth}" + (", refined" if conf.refine else "")
    loss = f"L1 + {conf.perceptual_weight:g} x perceptual" if conf.perceptual_weight > 0 else "L1"
    return (
        f"Attack: {who}. Training: {conf.steps} steps, batch {conf.batch_size}, Adam with learning rate "
        f"{conf.lr:g}, {conf.size} x {conf.size} attack images; {net}; {loss} loss."
    )


def _header(conf: PrivacyConfig, m: dict[str, float], oracle: bool) -> list[str]:
    """What was audited and how the attacker was trained (protocol, length, batch, learning rate, network)."""
    attack_set = f"{conf.num_attack} other" if conf.source == "synthetic" else "the attack folder's"
    lines = ["# Privacy audit", "", f"{int(m['images_audited'])} audited images; the attack trains on {attack_set} "
             "images.", "", protocol(conf)]  # fmt: skip
    if oracle:
        lines += ["", f"+SN masks: {ORACLE_NOTE}."]
    return lines + [""]


def write_report(out_dir: Path, conf: PrivacyConfig, m: dict[str, float], oracle: bool = False) -> None:
    """``privacy_report.md``: the header (:func:`_header`), the per-budget fidelity table and the re-identification
    table. ``oracle``: the features are a ``+SN`` method's on the benchmark's own masks, and the header says so."""
    lines = _header(conf, m, oracle)
    lines += ["| budget | PSNR in / out (dB) | SSIM in / out | MAE in / out | error ratio in/out | keypoints in mask | "
              "descriptor ink in mask |", "|---|---|---|---|---:|---:|---:|"]  # fmt: skip
    for b in conf.budgets:
        g = lambda k, b=b: m[f"{k}@{b}"]  # noqa: E731
        lines.append(
            f"| {b} | {g('psnr_in'):.2f} / {g('psnr_out'):.2f} | {g('ssim_in'):.3f} / {g('ssim_out'):.3f} | "
            f"{g('mae_in'):.4f} / {g('mae_out'):.4f} | {g('error_ratio'):.3f} | {g('keypoints_in_mask'):.2%} | "
            f"{g('ink_in_mask'):.2%} |"
        )
    reid = [(b, box) for b in conf.budgets for box in ("gt", "yolo") if f"reid_{box}_rank1_original@{b}" in m]
    if reid:
        lines += [
            "",
            "Re-identification (PRW queries vs the original gallery): Rank-1 / 5 / 10 / mAP (%)",
            "",
            "| budget | boxes | original | inversion | queries not found (inversion) |",
            "|---|---|---|---|---:|",
        ]
        for b, box in reid:
            r = lambda what, b=b, box=box: " / ".join(  # noqa: E731
                f"{m[f'reid_{box}_{k}_{what}@{b}']:.2f}" for k in ("rank1", "rank5", "rank10", "mAP")
            )
            lines.append(f"| {b} | {box} | {r('original')} | {r('inversion')} | "
                         f"{int(m[f'reid_{box}_queries_not_found_inversion@{b}'])} |")  # fmt: skip
    lines += ["", "Reconstructions: `grid_inversion@<budget>.png` (original | inversion).", ""]
    (out_dir / "privacy_report.md").write_text("\n".join(lines))
