"""Image pairs with ground-truth relative poses for the relative-pose benchmark.

Three sources: an IMC-2021 Phototourism folder, a SuperGlue / LoFTR pairs file, and a frame folder with a TUM
trajectory (e.g. Wild-SLAM). Every reader returns :class:`PosePair` with ``x1 = R x0 + t`` (camera 0 to camera 1).
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ...errors import DataError, MissingResourceError
from ...io.images import image_files

log = logging.getLogger("semavoid.eval")

__all__ = ["PosePair", "read_imc_pairs", "read_pairs_file", "no_pairs"]

IMC_LAYOUT = (
    "root/<scene>/set_100/images/*.jpg, root/<scene>/set_100/calibration/calibration_<stem>.h5 (datasets K, R, T) "
    "and optionally root/<scene>/set_100/new-vis-pairs/keys-th-0.1.npy (the IMC-2021 Phototourism validation data, "
    "https://www.cs.ubc.ca/research/image-matching-challenge/2021/data/)"
)


@dataclass
class PosePair:
    """Two images and their relative pose.

    Attributes:
        name0, name1: stable relative names (cache keys), e.g. ``"scene/stem.jpg"``.
        path0, path1: image files.
        K0, K1: ``(3,3)`` intrinsics.
        R: ``(3,3)`` and t: ``(3,)``: ``x1 = R x0 + t`` (camera-0 coordinates to camera-1).
        scene: the scene (IMC) or sequence name, for per-scene metrics.
    """

    name0: str
    name1: str
    path0: Path
    path1: Path
    K0: np.ndarray
    K1: np.ndarray
    R: np.ndarray
    t: np.ndarray
    scene: str = ""

    def __post_init__(self) -> None:
        where = f"pair {self.name0} - {self.name1}"
        for name, K in (("K0", self.K0), ("K1", self.K1)):
            K = np.asarray(K, np.float64)
            if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
                raise DataError(f"{where}: {name} must be a finite 3x3 matrix with fx, fy > 0, got {K.tolist()}")
            if not np.allclose(K[2], [0, 0, 1]):
                raise DataError(f"{where}: the last row of {name} must be [0, 0, 1], got {K[2].tolist()}")
        R, t = np.asarray(self.R, np.float64), np.asarray(self.t, np.float64).reshape(-1)
        if R.shape != (3, 3) or not np.isfinite(R).all() or not np.allclose(R @ R.T, np.eye(3), atol=1e-4):
            raise DataError(f"{where}: the ground-truth R is not a rotation matrix: {R.tolist()}")
        if t.shape != (3,) or not np.isfinite(t).all():
            raise DataError(f"{where}: the ground-truth t must be 3 finite values, got {t.tolist()}")


def no_pairs(where: str) -> DataError:
    return DataError(f"no image pairs found in {where}; check the files and the filters (gap, min_baseline)")


# --- IMC-2021 Phototourism -------------------------------------------------------------------------------------


def _imc_calibration(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if not path.is_file():
        raise MissingResourceError(f"IMC calibration file missing: {path}. Expected layout: {IMC_LAYOUT}")
    try:
        with h5py.File(path, "r") as f:
            K, R, T = (np.asarray(f[k][()], np.float64) for k in ("K", "R", "T"))
    except (OSError, KeyError) as exc:
        raise DataError(f"cannot read K, R, T from {path}: {exc}") from None
    return K.reshape(3, 3), R.reshape(3, 3), T.reshape(3)


def _imc_keys(path: Path, stems: set[str]) -> list[tuple[str, str]]:
    try:
        keys = np.load(path)  # never allow_pickle: a pickled object array could run code
    except ValueError:
        raise DataError(
            f"{path} is an object array that only pickle can read; semavoid does not unpickle files. Re-save it as "
            "strings: np.save(path, np.load(path, allow_pickle=True).astype(str)) (only if you trust the file)"
        ) from None
    pairs = []
    for key in np.asarray(keys).reshape(-1):
        key = key.decode() if isinstance(key, bytes) else str(key)
        parts = key.split("-")
        # a stem could itself hold '-', so take the split whose two halves are both known images
        cands = [("-".join(parts[:i]), "-".join(parts[i:])) for i in range(1, len(parts))]
        hit = [c for c in cands if c[0] in stems and c[1] in stems]
        if not hit:
            raise DataError(f"{path}: pair key {key!r} does not name two images of the scene")
        pairs.append(hit[0])
    return pairs


def read_imc_pairs(root: str | Path, scenes: list[str] | None = None, all_pairs: bool = False) -> list[PosePair]:
    """Pairs of IMC-2021 Phototourism scenes (layout in ``IMC_LAYOUT``).

    Args:
        root: the folder holding one sub-folder per scene.
        scenes: scene names; None = every sub-folder with a ``set_100``.
        all_pairs: every image pair even where the covisibility key file exists.

    Returns:
        the pairs of ``new-vis-pairs/keys-th-0.1.npy``, or all image pairs of a scene without that file.
    """
    root = Path(root)
    if not root.is_dir():
        raise MissingResourceError(f"IMC root folder not found: {root}. Expected layout: {IMC_LAYOUT}")
    if scenes is None:
        scenes = sorted(p.name for p in root.iterdir() if (p / "set_100").is_dir())
        if not scenes:
            raise MissingResourceError(f"no scene folder with set_100/ in {root}. Expected layout: {IMC_LAYOUT}")
    out: list[PosePair] = []
    for scene in scenes:
        base = root / scene / "set_100"
        if not (base / "images").is_dir():
            raise MissingResourceError(f"IMC scene images not found: {base / 'images'}. Expected layout: {IMC_LAYOUT}")
        images = {p.stem: p for p in image_files(base / "images")}
        keys = base / "new-vis-pairs" / "keys-th-0.1.npy"
        if keys.is_file() and not all_pairs:
            pairs = _imc_keys(keys, set(images))
        else:
            log.info("%s: no %s, using all %d image pairs", scene, keys.name, len(images) * (len(images) - 1) // 2)
            pairs = list(itertools.combinations(sorted(images), 2))
        calib: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for s0, s1 in pairs:
            for s in (s0, s1):
                if s not in calib:
                    calib[s] = _imc_calibration(base / "calibration" / f"calibration_{s}.h5")
            (K0, R0, T0), (K1, R1, T1) = calib[s0], calib[s1]
            # x_c = R x_w + T for each camera, so x_c1 = R1 R0^T x_c0 + (T1 - R1 R0^T T0)
            R = R1 @ R0.T
            p0, p1 = images[s0], images[s1]
            out.append(PosePair(f"{scene}/{p0.name}", f"{scene}/{p1.name}", p0, p1, K0, K1, R, T1 - R @ T0, scene))
    if not out:
        raise no_pairs(str(root))
    return out


# --- SuperGlue / LoFTR pairs file ------------------------------------------------------------------------------


def read_pairs_file(pairs_file: str | Path, images: str | Path) -> list[PosePair]:
    """Pairs of a text file in the SuperGlue / LoFTR format.

    Each line: ``name0 name1 rot0 rot1 K0 (9 values, row-major) K1 (9) T_0to1 (16, row-major 4x4)``; names are
    relative to ``images``. Empty lines and lines starting with ``#`` are skipped. EXIF rotations must be 0.
    """
    pairs_file, images = Path(pairs_file), Path(images)
    fmt = "each line: name0 name1 rot0 rot1 K0(9) K1(9) T_0to1(16), image names relative to the image root"
    if not pairs_file.is_file():
        raise MissingResourceError(f"pairs file not found: {pairs_file} ({fmt}); set pairs_file=...")
    if not images.is_dir():
        raise MissingResourceError(f"image root not found: {images}; set images=<folder the pair names are under>")
    out: list[PosePair] = []
    for no, line in enumerate(pairs_file.read_text().splitlines(), 1):
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        if len(tok) != 38:
            raise DataError(f"{pairs_file}:{no}: expected 38 values ({fmt}), got {len(tok)}")
        try:
            rot0, rot1 = int(tok[2]), int(tok[3])
            vals = np.array(tok[4:], np.float64)
        except ValueError:
            raise DataError(f"{pairs_file}:{no}: non-numeric value ({fmt})") from None
        if rot0 or rot1:
            raise DataError(
                f"{pairs_file}:{no}: EXIF rotations rot0={rot0}, rot1={rot1} are not supported (the poses would have "
                "to be rotated with the images); use a pairs file with upright images (rot0 = rot1 = 0)"
            )
        T = vals[18:].reshape(4, 4)
        path0, path1 = images / tok[0], images / tok[1]
        K0, K1 = vals[:9].reshape(3, 3), vals[9:18].reshape(3, 3)
        scene = Path(tok[0]).parent.as_posix()
        out.append(PosePair(tok[0], tok[1], path0, path1, K0, K1, T[:3, :3], T[:3, 3].copy(), scene))
    if not out:
        raise no_pairs(str(pairs_file))
    missing = sorted({str(p) for pair in out for p in (pair.path0, pair.path1) if not p.is_file()})
    if missing:
        raise MissingResourceError(
            f"{len(missing)} image(s) named in {pairs_file} not found under {images}, e.g. {missing[0]}; set images=..."
        )
    return out
