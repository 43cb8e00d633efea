"""Frame pairs of sequences with a TUM trajectory (e.g. Wild-SLAM) for the relative-pose benchmark."""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import ConfigError, DataError, MissingResourceError
from ...io.images import IMAGE_EXTS, image_files
from .pairs import PosePair, no_pairs

log = logging.getLogger("semavoid.eval")

__all__ = ["TrajectorySequence", "read_frame_poses", "read_trajectory_pairs", "read_sequences", "sequence_name",
           "quaternion_to_matrix", "natural_key"]  # fmt: skip

# frame folders of the TUM RGB-D layout (<sequence>/rgb/ next to <sequence>/groundtruth.txt): named by the parent
FRAME_FOLDERS = ("rgb", "images", "color", "frames")


@dataclass
class TrajectorySequence:
    """One sequence of the ``trajectory`` format.

    Attributes:
        root: the frame folder.
        trajectory: its TUM file (camera-to-world).
        intrinsics: ``[fx, fy, cx, cy]`` pixels; None = the benchmark's ``intrinsics``.
        name: the sequence's name in metric keys and cache keys; "" = :func:`sequence_name` of ``root``.
    """

    root: str = ""
    trajectory: str = ""
    intrinsics: list[float] | None = None
    name: str = ""


def sequence_name(frames: str | Path) -> str:
    """The frame folder's name, or its parent's for a TUM-layout folder (``ball/rgb`` -> ``ball``)."""
    frames = Path(frames)
    return frames.parent.name if frames.name in FRAME_FOLDERS and frames.parent.name else frames.name


def natural_key(path: Path) -> list:
    """Sort key with numbers compared as numbers (``frame2`` before ``frame10``)."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """``(4,)`` quaternion ``(qx, qy, qz, qw)`` (TUM order) -> ``(3,3)`` rotation matrix."""
    q = np.asarray(q, np.float64)
    n = np.linalg.norm(q)
    if n < 1e-12:
        raise DataError("zero quaternion in the trajectory")
    x, y, z, w = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _read_tum(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``(F,)`` timestamps and ``(F,4,4)`` camera-to-world poses of a TUM trajectory file."""
    stamps, poses = [], []
    for no, line in enumerate(path.read_text().splitlines(), 1):
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        try:
            v = [float(x) for x in tok]
        except ValueError:
            raise DataError(f"{path}:{no}: non-numeric value (TUM format: timestamp tx ty tz qx qy qz qw)") from None
        if len(v) != 8:
            raise DataError(f"{path}:{no}: expected 8 values (timestamp tx ty tz qx qy qz qw), got {len(v)}")
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = quaternion_to_matrix(np.array(v[4:])), v[1:4]
        stamps.append(v[0])
        poses.append(T)
    if not poses:
        raise DataError(f"{path}: no poses (TUM format: timestamp tx ty tz qx qy qz qw per line)")
    return np.array(stamps), np.stack(poses)


def _match_frames(frames: list[Path], stamps: np.ndarray, poses: np.ndarray, tol: float, traj: Path) -> list:
    """``[(frame, T_wc (4,4))]``: by index when the counts agree, else by numeric file stem == timestamp."""
    if len(frames) == len(stamps):
        return list(zip(frames, poses))
    out = []
    for f in frames:
        try:
            ts = float(f.stem)
        except ValueError:
            continue
        i = int(np.argmin(np.abs(stamps - ts)))
        if abs(stamps[i] - ts) <= tol:
            out.append((f, poses[i]))
    if len(out) < 2:
        raise DataError(
            f"{len(frames)} frames but {len(stamps)} poses in {traj}, and only {len(out)} frame(s) have a numeric "
            f"file name within {tol} s of a timestamp; give one pose per frame, or name frames by their timestamp"
        )
    log.info("trajectory: matched %d of %d frames to poses by timestamp", len(out), len(frames))
    return out


def read_frame_poses(
    frames: str | Path, trajectory: str | Path, tolerance: float = 0.02
) -> list[tuple[Path, np.ndarray]]:
    """The frames of a folder (natural name order) with their camera-to-world poses ``(4,4)`` from a TUM trajectory:
    by index when the counts agree, else by numeric file stem within ``tolerance`` seconds of a timestamp."""
    frames, trajectory = Path(frames), Path(trajectory)
    if not frames.is_dir():
        raise MissingResourceError(f"frame folder not found: {frames}; set root=<folder of the sequence's images>")
    if not trajectory.is_file():
        raise MissingResourceError(
            f"trajectory file not found: {trajectory}; set trajectory=<TUM file: timestamp tx ty tz qx qy qz qw>"
        )
    # natural order: frame_2 before frame_10, or a gap of 30 frames would not be 30 frames
    files = sorted(image_files(frames), key=natural_key)
    if not files:
        raise MissingResourceError(f"no images ({', '.join(IMAGE_EXTS)}) in the frame folder {frames}")
    stamps, poses = _read_tum(trajectory)
    return _match_frames(files, stamps, poses, tolerance, trajectory)


def read_trajectory_pairs(
    frames: str | Path,
    trajectory: str | Path,
    intrinsics: list[float] | None,
    gap: int = 30,
    min_baseline: float = 0.10,
    tolerance: float = 0.02,
    name: str = "",
) -> list[PosePair]:
    """Pairs ``(i, i + gap)`` of a frame folder (natural name order) with a TUM camera-to-world trajectory.

    Args:
        frames: the image folder.
        trajectory: ``timestamp tx ty tz qx qy qz qw`` per line (camera-to-world, ``#`` lines skipped).
        intrinsics: ``[fx, fy, cx, cy]`` in pixels, shared by all frames.
        gap: frame offset of a pair.
        min_baseline: pairs whose camera centres are closer (trajectory units, usually metres) are dropped.
        tolerance: seconds, when frames are matched to poses by timestamp.
        name: the sequence (``PosePair.scene`` and the prefix of the image names); "" = :func:`sequence_name`.
    """
    frames, trajectory = Path(frames), Path(trajectory)
    if intrinsics is None or len(intrinsics) != 4:
        raise ConfigError(f"the trajectory format needs intrinsics=[fx, fy, cx, cy] (pixels), got {intrinsics}")
    if int(gap) < 1 or min_baseline < 0:
        raise ConfigError(f"gap must be >= 1 and min_baseline >= 0, got gap={gap}, min_baseline={min_baseline}")
    matched = read_frame_poses(frames, trajectory, tolerance)
    fx, fy, cx, cy = (float(v) for v in intrinsics)
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]])
    name = name or sequence_name(frames)
    out: list[PosePair] = []
    short = 0
    for i in range(len(matched) - int(gap)):
        (f0, T_wc0), (f1, T_wc1) = matched[i], matched[i + int(gap)]
        if np.linalg.norm(T_wc0[:3, 3] - T_wc1[:3, 3]) < min_baseline:
            short += 1
            continue
        T = np.linalg.inv(T_wc1) @ T_wc0  # camera 0 -> world -> camera 1
        name0, name1 = f"{name}/{f0.name}", f"{name}/{f1.name}"
        out.append(PosePair(name0, name1, f0, f1, K, K.copy(), T[:3, :3], T[:3, 3].copy(), name))
    log.info(
        "trajectory %s: %d pairs %d frames apart; %d dropped with a baseline < %g",
        name, len(out), gap, short, min_baseline,
    )  # fmt: skip
    if not out:
        raise no_pairs(f"{frames} ({len(matched)} frames, gap={gap}, min_baseline={min_baseline})")
    return out


def read_sequences(
    sequences: Sequence[TrajectorySequence],
    intrinsics: list[float] | None,
    gap: int = 30,
    min_baseline: float = 0.10,
) -> list[PosePair]:
    """The pairs of several sequences, in order (:func:`read_trajectory_pairs` for each).

    Args:
        sequences: the sequences; each without ``intrinsics`` takes ``intrinsics``.
        intrinsics: the shared ``[fx, fy, cx, cy]``.
        gap, min_baseline: as :func:`read_trajectory_pairs`.

    Raises:
        ConfigError: a sequence without ``root`` or ``trajectory``, or two sequences of one name (metric and cache
            keys would mix them).
    """
    names: dict[str, str] = {}
    for i, seq in enumerate(sequences):  # every sequence checked before any is read
        if not seq.root or not seq.trajectory:
            raise ConfigError(f"benchmark.sequences[{i}] needs root (the frame folder) and trajectory (its TUM file)")
        name = seq.name or sequence_name(seq.root)
        if name in names:
            raise ConfigError(
                f"benchmark.sequences {names[name]} and {seq.root} are both named {name!r}; give one a name: "
                "{root: ..., trajectory: ..., name: ...}"
            )
        names[name] = seq.root
    out: list[PosePair] = []
    for name, seq in zip(names, sequences):
        intr = list(seq.intrinsics) if seq.intrinsics is not None else intrinsics
        out += read_trajectory_pairs(seq.root, seq.trajectory, intr, gap, min_baseline, name=name)
    return out
