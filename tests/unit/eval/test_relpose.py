"""Relative-pose benchmark: metrics, estimation on a synthetic two-view scene, readers and the end-to-end run."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from semavoid.errors import DataError, MissingResourceError
from semavoid.eval.core.cache import FeatureCache
from semavoid.eval.core.registry import BENCHMARKS
from semavoid.eval.geometry import estimate_relative_pose
from semavoid.eval.relpose.benchmark import RelPoseConfig, run_relpose
from semavoid.eval.relpose.pairs import read_imc_pairs, read_pairs_file
from semavoid.eval.relpose.pose_errors import (
    accuracy_at,
    mean_average_accuracy,
    pose_error_deg,
    rotation_error_deg,
    translation_error_deg,
)
from semavoid.eval.relpose.trajectory import read_trajectory_pairs
from semavoid.features import Features

K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])


def rot(axis: list[float], deg: float) -> np.ndarray:
    a = np.asarray(axis, np.float64)
    return cv2.Rodrigues(a / np.linalg.norm(a) * math.radians(deg))[0]


def scene(n_cams: int = 3, n_pts: int = 300, seed: int = 0):
    """World points in front of every camera; camera i: yaw 10*i deg, centre (0.5 i, 0.05 i, 0) (world-to-camera)."""
    rng = np.random.default_rng(seed)
    X = rng.uniform([-2, -1.5, 4], [2, 1.5, 8], (n_pts, 3))
    cams = []
    for i in range(n_cams):
        R = rot([0, 1, 0], 10.0 * i)
        cams.append((R, -R @ np.array([0.5 * i, 0.05 * i, 0.0])))
    return X, cams


def project(X: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    x = (X @ R.T + t) @ K.T
    assert (x[:, 2] > 0).all()
    return x[:, :2] / x[:, 2:]


def relative(cams, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
    (R0, t0), (R1, t1) = cams[i], cams[j]
    return R1 @ R0.T, t1 - R1 @ R0.T @ t0


# --- metrics -----------------------------------------------------------------------------------------------------


def test_rotation_and_translation_errors():
    R7 = rot([1, 2, 3], 7.0)
    assert rotation_error_deg(R7, np.eye(3)) == pytest.approx(7.0, abs=1e-6)
    R = rot([0, 0, 1], 40.0)
    assert rotation_error_deg(R @ R7, R) == pytest.approx(7.0, abs=1e-6)
    assert rotation_error_deg(np.eye(3), np.eye(3)) == 0.0
    t = np.array([1.0, 2.0, -0.5])
    assert translation_error_deg(-t, t) == pytest.approx(0.0, abs=1e-5)
    t30 = np.array([math.cos(math.radians(30)), math.sin(math.radians(30)), 0.0])
    assert translation_error_deg(3 * t30, np.array([1.0, 0, 0])) == pytest.approx(30.0, abs=1e-6)
    assert translation_error_deg(-t30, np.array([1.0, 0, 0])) == pytest.approx(30.0, abs=1e-6)
    assert pose_error_deg(R7, t30, np.eye(3), np.array([1.0, 0, 0])) == pytest.approx(30.0, abs=1e-6)
    with pytest.raises(DataError):
        translation_error_deg(t, np.zeros(3))


def test_accuracy_and_maa():
    errors = [0.5, 3.0, 7.0, float("inf")]
    acc = accuracy_at(errors, [1, 5, 10])
    assert acc == {1.0: 0.25, 5.0: 0.5, 10.0: 0.75}
    # strict "<": thresholds 1,2,3 -> 1/4 each; 4,5,6,7 -> 2/4; 8,9,10 -> 3/4; (0.75 + 2 + 2.25) / 10 = 0.5
    assert mean_average_accuracy(errors, 10) == pytest.approx(0.5)
    assert mean_average_accuracy([float("inf")] * 3) == 0.0


# --- estimation --------------------------------------------------------------------------------------------------


def test_estimate_relative_pose_synthetic():
    X, cams = scene(2, 200)
    rng = np.random.default_rng(1)
    kp0 = project(X, *cams[0]) + rng.normal(0, 0.3, (len(X), 2))
    kp1 = project(X, *cams[1]) + rng.normal(0, 0.3, (len(X), 2))
    R_gt, t_gt = relative(cams, 0, 1)
    est = estimate_relative_pose(kp0, kp1, K, K, threshold_px=1.0, confidence=0.99999, max_iters=10000)
    assert est is not None
    R, t, inliers = est
    assert rotation_error_deg(R, R_gt) < 1.0
    assert translation_error_deg(t, t_gt) < 1.0
    assert float(t @ t_gt) > 0  # the chirality check fixes the sign too
    assert inliers.shape == (len(X),) and inliers.mean() > 0.8
    assert estimate_relative_pose(kp0[:4], kp1[:4], K, K) is None


# --- readers -----------------------------------------------------------------------------------------------------


def write_image(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), np.full((8, 8, 3), 128, np.uint8))


def pairs_line(n0: str, n1: str, R: np.ndarray, t: np.ndarray, rot0: int = 0) -> str:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    vals = [*K.reshape(-1), *K.reshape(-1), *T.reshape(-1)]
    return " ".join([n0, n1, str(rot0), "0", *(f"{v:.17g}" for v in vals)])


def test_pairs_file_rejects_rotation_and_missing(tmp_path):
    write_image(tmp_path / "img" / "a.png")
    write_image(tmp_path / "img" / "b.png")
    f = tmp_path / "pairs.txt"
    f.write_text(pairs_line("a.png", "b.png", np.eye(3), np.ones(3), rot0=1) + "\n")
    with pytest.raises(DataError, match="EXIF"):
        read_pairs_file(f, tmp_path / "img")
    f.write_text("# comment\n" + pairs_line("a.png", "c.png", np.eye(3), np.ones(3)) + "\n")
    with pytest.raises(MissingResourceError, match="c.png"):
        read_pairs_file(f, tmp_path / "img")
    with pytest.raises(MissingResourceError):
        read_pairs_file(tmp_path / "nope.txt", tmp_path / "img")
    f.write_text("# only a comment\n")
    with pytest.raises(DataError, match="no image pairs"):
        read_pairs_file(f, tmp_path / "img")


def test_missing_roots(tmp_path):
    with pytest.raises(MissingResourceError, match="set_100"):
        read_imc_pairs(tmp_path / "nope")
    with pytest.raises(MissingResourceError, match="frame folder"):
        read_trajectory_pairs(tmp_path / "nope", tmp_path / "traj.txt", [500, 500, 320, 240])


def tum_line(ts: float, T_wc: np.ndarray) -> str:
    qx, qy, qz, qw = quat(T_wc[:3, :3])
    return " ".join(f"{v:.9f}" for v in [ts, *T_wc[:3, 3], qx, qy, qz, qw])


def quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """(qx, qy, qz, qw) of a rotation by its axis-angle (independent of the reader's conversion)."""
    rv = cv2.Rodrigues(R)[0].reshape(3)
    ang = float(np.linalg.norm(rv))
    axis = rv / ang if ang > 0 else np.zeros(3)
    return (*(axis * math.sin(ang / 2)), math.cos(ang / 2))


def trajectory(n: int = 70) -> list[np.ndarray]:
    """Still for frames 0..30, then 0.011 m per frame along x; yaw 0.5 deg per frame throughout."""
    out = []
    for i in range(n):
        T = np.eye(4)
        T[:3, :3] = rot([0, 1, 0], 0.5 * i)
        T[:3, 3] = [0.011 * max(0, i - 30), 0, 0]
        out.append(T)
    return out


def test_trajectory_reader(tmp_path):
    poses = trajectory()
    frames = tmp_path / "seq"
    for i in range(len(poses)):
        write_image(frames / f"{i:06d}.png")
    traj = tmp_path / "traj.txt"
    traj.write_text("# timestamp tx ty tz qx qy qz qw\n" + "\n".join(tum_line(i / 30, T) for i, T in enumerate(poses)))
    pairs = read_trajectory_pairs(frames, traj, [500, 500, 320, 240], gap=30, min_baseline=0.10)
    # pair (i, i+30): baseline 0.011 i for i <= 30 (kept from i = 10), 0.33 after: i = 10..39
    assert len(pairs) == 30
    assert pairs[0].name0 == "seq/000010.png" and pairs[0].name1 == "seq/000040.png"
    p = pairs[5]  # frames 15 and 45
    R_wc0, c0, R_wc1, c1 = poses[15][:3, :3], poses[15][:3, 3], poses[45][:3, :3], poses[45][:3, 3]
    np.testing.assert_allclose(p.R, R_wc1.T @ R_wc0, atol=1e-6)
    np.testing.assert_allclose(p.t, R_wc1.T @ (c0 - c1), atol=1e-6)
    np.testing.assert_allclose(p.K0, K)
    assert len(read_trajectory_pairs(frames, traj, [500, 500, 320, 240], gap=30, min_baseline=0.0)) == 40
    # one pose fewer than frames: frames are matched by numeric file name == timestamp, so frame i needs ts i
    traj.write_text("\n".join(tum_line(i, T) for i, T in enumerate(poses[:-1])))
    assert len(read_trajectory_pairs(frames, traj, [500, 500, 320, 240], gap=30, min_baseline=0.10)) == 29
    traj.write_text("\n".join(tum_line(i + 0.5, T) for i, T in enumerate(poses[:-1])))
    with pytest.raises(DataError, match="70 frames but 69 poses"):
        read_trajectory_pairs(frames, traj, [500, 500, 320, 240])


def test_imc_reader(tmp_path):
    _, cams = scene(3)
    base = tmp_path / "imc" / "brandenburg" / "set_100"
    for i, (R, t) in enumerate(cams):
        write_image(base / "images" / f"im{i}.jpg")
        (base / "calibration").mkdir(exist_ok=True)
        with h5py.File(base / "calibration" / f"calibration_im{i}.h5", "w") as f:
            f["K"], f["R"], f["T"] = K, R, t.reshape(3, 1)
    pairs = read_imc_pairs(tmp_path / "imc")
    assert [(p.name0, p.name1) for p in pairs] == [
        ("brandenburg/im0.jpg", "brandenburg/im1.jpg"),
        ("brandenburg/im0.jpg", "brandenburg/im2.jpg"),
        ("brandenburg/im1.jpg", "brandenburg/im2.jpg"),
    ]
    (base / "new-vis-pairs").mkdir()
    np.save(base / "new-vis-pairs" / "keys-th-0.1.npy", np.array(["im2-im0", "im1-im2"]))
    pairs = read_imc_pairs(tmp_path / "imc", ["brandenburg"])
    assert len(pairs) == 2 and pairs[0].name0 == "brandenburg/im2.jpg" and pairs[0].scene == "brandenburg"
    R_gt, t_gt = relative(cams, 2, 0)
    np.testing.assert_allclose(pairs[0].R, R_gt, atol=1e-9)
    np.testing.assert_allclose(pairs[0].t, t_gt, atol=1e-9)
    (base / "calibration" / "calibration_im1.h5").unlink()
    with pytest.raises(MissingResourceError, match="calibration_im1.h5"):
        read_imc_pairs(tmp_path / "imc")


# --- end to end ----------------------------------------------------------------------------------------------------


class StubExtractor:
    """Keypoints = exact projections of the scene points; descriptor = one random unit vector per 3D point."""

    metric = "l2"
    max_keypoints = 1000

    def __init__(self, X: np.ndarray, cams, seed: int = 0, cam_of: dict[str, int] | None = None):
        rng = np.random.default_rng(seed)
        self.cam_of = cam_of  # image name -> camera index; default: the last digit of the file stem
        d = rng.normal(size=(32, len(X)))
        self.desc = (d / np.linalg.norm(d, axis=0)).astype(np.float32)
        self.X, self.cams, self.rng = X, cams, rng
        self.calls: list[str] = []

    def identity(self) -> dict:
        return {"class": "stub"}

    def __call__(self, image: np.ndarray, record) -> Features:
        assert image.shape == (8, 8, 3) and image.dtype == np.uint8
        self.calls.append(record["name"])
        name = record["name"]
        kp = project(self.X, *self.cams[self.cam_of[name] if self.cam_of else int(Path(name).stem[-1])])
        perm = self.rng.permutation(len(self.X))  # shuffled, so matching has to find the correspondences
        return Features(kp[perm].astype(np.float32), np.ones(len(perm), np.float32), self.desc[:, perm])


def test_run_relpose_end_to_end(tmp_path):
    X, cams = scene(3)
    lines = []
    for i, j in [(0, 1), (1, 2), (0, 2)]:
        lines.append(pairs_line(f"seq/im{i}.png", f"seq/im{j}.png", *relative(cams, i, j)))
        for k in (i, j):
            write_image(tmp_path / "img" / "seq" / f"im{k}.png")
    (tmp_path / "pairs.txt").write_text("\n".join(lines) + "\n")
    extractor = StubExtractor(X, cams)
    conf = RelPoseConfig(format="pairs", pairs_file=str(tmp_path / "pairs.txt"), images=str(tmp_path / "img"))
    res = run_relpose(FeatureCache(None, extractor), conf, tmp_path / "out")
    assert res.metrics["maa@10"] == res.metrics["maa@1"] == 1.0
    assert not any("/" in k for k in res.metrics)  # a pairs file has no groups
    assert res.metrics["acc@1"] == res.metrics["acc@5"] == res.metrics["acc@10"] == 1.0
    assert res.metrics["pairs"] == 3 and res.metrics["failed"] == 0
    assert res.metrics["mre"] < 1.0 and res.metrics["mte"] < 1.0
    assert len(res.rows) == 3
    for row in res.rows:
        assert row["matches"] == len(X) and row["inliers"] > 0.9 * len(X)
        assert row["err_R"] < 1.0 and row["err_t"] < 1.0 and row["err"] == max(row["err_R"], row["err_t"])
    xs, ys = res.curves["accuracy"]
    assert xs == [float(t) for t in range(1, 11)] and ys == [1.0] * 10
    assert BENCHMARKS["relpose"].run is run_relpose
    # max_pairs keeps an even spread: the first and the last pair
    conf.max_pairs = 2
    res = run_relpose(FeatureCache(None, extractor), conf, tmp_path / "out")
    assert [r["name0"] + r["name1"] for r in res.rows] == ["seq/im0.pngseq/im1.png", "seq/im0.pngseq/im2.png"]


def test_invalid_ground_truth_geometry_is_a_clear_error():
    from semavoid.errors import DataError
    from semavoid.eval.relpose.pairs import PosePair

    K, R, t = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]), np.eye(3), np.array([1.0, 0, 0])
    PosePair("a", "b", Path("a"), Path("b"), K, K, R, t)
    with pytest.raises(DataError, match="fx, fy > 0"):
        PosePair("a", "b", Path("a"), Path("b"), np.zeros((3, 3)), K, R, t)
    with pytest.raises(DataError, match="not a rotation"):
        PosePair("a", "b", Path("a"), Path("b"), K, K, 2 * R, t)
    with pytest.raises(DataError, match="finite"):
        PosePair("a", "b", Path("a"), Path("b"), K, K, R, np.array([np.nan, 0, 0]))
