"""A PRW-layout folder rendered from the demo's scenes, for running the re-identification probe offline.

Each identity is a demo ``person`` silhouette with its own outfit (top and bottom clothing colours, texture, size),
seen by every camera on fresh demo backgrounds; a camera changes the illumination a little. The attacker's images
(``attack/``) are demo scenes from the training split, so the attack never sees an audited frame. The demo student
was trained to avoid exactly these silhouettes, which makes the folder a small, honest stand-in for PRW: what it
measures is whether a person can be re-identified from an inversion of each detector's features.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..data.synthetic import OBJ_CONTRAST, SceneConfig, _person_mask, _texture, render_scene
from ..utils import require

__all__ = ["write_synthetic_prw"]

# the demo's clothing palette (RGB in [0,1]): the colours its student learnt to avoid
_COLOURS = np.array([[0.9, 0.15, 0.15], [0.95, 0.55, 0.1], [0.85, 0.2, 0.6], [0.95, 0.85, 0.1]], np.float32)


def _outfit(pid: int, seed: int) -> dict:
    rng = np.random.default_rng((seed, 7919, pid))
    n = len(_COLOURS)
    top, bottom = (pid - 1) % n, (pid - 1 + 1 + (pid - 1) // n % (n - 1)) % n  # distinct pairs for n*(n-1) people
    kind = ("dots", "checker")[(pid - 1) // (n * (n - 1)) % 2]
    return {"top": _COLOURS[top], "bottom": _COLOURS[bottom], "kind": kind, "size": float(rng.uniform(0.35, 0.5)),
            "texture_seed": int(rng.integers(1 << 30))}  # fmt: skip


def _paste(img: np.ndarray, outfit: dict, cx: int, cy: int, gain: float) -> tuple[np.ndarray, tuple[int, ...]]:
    h, w = img.shape[:2]
    size = int(outfit["size"] * h)
    m = _person_mask(h, w, cx, cy, size)
    legs = np.zeros_like(m)
    legs[cy + int(0.1 * size) :] = True
    for part, colour in ((m & ~legs, outfit["top"]), (m & legs, outfit["bottom"])):
        rng = np.random.default_rng(outfit["texture_seed"])  # the same texture in every frame
        tex = _texture(rng, h, w, np.clip(colour * gain, 0, 1), outfit["kind"], OBJ_CONTRAST)
        img[part] = tex[part]
    ys, xs = np.nonzero(m)
    return m, (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1)


def _pick_people(
    rng: np.random.Generator, identities: int, outfits: dict[int, dict], stranger: dict
) -> list[tuple[int, dict]]:
    """One or two of the ``identities`` as ``(pid, outfit)``, and sometimes the stranger (id -2)."""
    people = [(int(p), outfits[int(p)]) for p in rng.choice(identities, int(rng.integers(1, 3)), False) + 1]
    if rng.random() < 0.3:
        people.append((-2, stranger))
    return people


def _place_people(
    img: np.ndarray, people: list[tuple[int, dict]], size: int, gain: float, rng: np.random.Generator
) -> tuple[np.ndarray, list[list[int]]]:
    """Paste ``people`` side by side into ``img`` (``(size,size,3)`` float in [0,1], changed in place).

    Returns:
        the ``(size,size)`` uint8 labels (255 on a person) and one PRW box row ``[pid, x, y, w, h]`` per person.
    """
    slots = rng.permutation(np.linspace(size * 0.2, size * 0.8, len(people)).astype(int))
    rows, labels = [], np.zeros((size, size), np.uint8)
    for (pid, outfit), cx in zip(people, slots):
        cy = int(rng.integers(int(size * 0.45), int(size * 0.55)))
        m, (x0, y0, x1, y1) = _paste(img, outfit, int(cx), cy, gain)
        labels[m] = 255
        rows.append([pid, x0, y0, x1 - x0, y1 - y0])
    return labels, rows


def _write_frame(
    root: Path, name: str, img: np.ndarray, labels: np.ndarray, rows: list[list[int]], rng: np.random.Generator
) -> None:
    """The frame (``img`` ``(H,W,3)`` in [0,1], with sensor noise), its label PNG and its PRW annotation file."""
    savemat = require("scipy.io", "the synthetic PRW set").savemat
    u8 = np.round(np.clip(img + rng.normal(0, 0.01, img.shape), 0, 1) * 255).astype(np.uint8)
    cv2.imwrite(str(root / "frames" / f"{name}.png"), u8[..., ::-1])
    cv2.imwrite(str(root / "labels" / f"{name}.png"), labels)  # exact silhouettes: {person: 255}
    savemat(str(root / "annotations" / f"{name}.png.mat"), {"box_new": np.array(rows, np.float64)})


def _write_index(root: Path, names: list[str], queries: list[str]) -> None:
    """PRW's list of test frames and its query file."""
    savemat = require("scipy.io", "the synthetic PRW set").savemat
    savemat(str(root / "frame_test.mat"), {"img_index_test": np.array(names, dtype=object).reshape(-1, 1)})
    (root / "query_info.txt").write_text("\n".join(queries) + "\n")


def _write_attack_images(root: Path, count: int, size: int, seed: int) -> None:
    """``count`` scenes of the demo's training split, as the attacker's own photos."""
    scene = SceneConfig(height=size, width=size)
    for i in range(count):
        img, _ = render_scene((seed, 0, i), scene)
        cv2.imwrite(str(root / "attack" / f"{i:06d}.png"), np.round(img * 255).astype(np.uint8)[..., ::-1])


def write_synthetic_prw(
    root: str | Path,
    identities: int = 12,
    cameras: int = 2,
    frames_per_camera: int = 48,
    size: int = 96,
    attack_images: int = 256,
    seed: int = 0,
) -> dict[str, int]:
    """Write ``frames/``, ``annotations/``, ``frame_test.mat``, ``query_info.txt`` (PRW's layout), ``attack/`` and
    ``labels/`` (the people's exact silhouettes as label PNGs, ``{person: 255}``).

    Every frame shows one or two identities (and sometimes a person of unknown identity, id -2). The queries are
    the identities' appearances in camera 1's first half of frames; the gallery is every labelled person.

    Args:
        root: output folder (created). identities: how many people. cameras, frames_per_camera: the frames.
        size: frame side in pixels. attack_images: demo training scenes for the attacker. seed: everything.

    Returns:
        counts of frames, queries, gallery boxes and attack images.
    """
    require("scipy.io", "the synthetic PRW set")  # before anything is written

    root = Path(root)
    for d in ("frames", "annotations", "attack", "labels"):
        (root / d).mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng((seed, 104729))
    outfits = {pid: _outfit(pid, seed) for pid in range(1, identities + 1)}
    stranger = {"top": _COLOURS[0] * 0.6, "bottom": _COLOURS[3] * 0.6, "kind": "checker", "size": 0.4,
                "texture_seed": 1}  # fmt: skip
    background = SceneConfig(height=size, width=size, objects=(0, 0))
    names, queries, n_gallery = [], [], 0
    for cam in range(1, cameras + 1):
        gain = 1.0 - 0.12 * (cam - 1)  # another camera, another exposure
        for t in range(1, frames_per_camera + 1):
            name = f"c{cam}s1_{t:06d}"
            img, _ = render_scene((seed, 31337, cam, t), background)
            labels, rows = _place_people(img, _pick_people(rng, identities, outfits, stranger), size, gain, rng)
            _write_frame(root, name, img, labels, rows, rng)
            names.append(f"{name}.png")
            n_gallery += sum(pid > 0 for pid, *_ in rows)
            if cam == 1 and t <= frames_per_camera // 2:
                queries += [f"{pid} {x} {y} {w} {h} {name}.png" for pid, x, y, w, h in rows if pid > 0]
    _write_index(root, names, queries)
    _write_attack_images(root, attack_images, size, seed)
    return {"frames": len(names), "queries": len(queries), "gallery": n_gallery, "attack": attack_images}
