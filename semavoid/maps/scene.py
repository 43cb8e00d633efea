"""An embedded multi-view scene for mapping: the demo's textures and objects placed in 3D, seen by calibrated views.

The layout is a courtyard: a ground plane and three walls covered in the demo's background clutter
(:func:`semavoid.data.synthetic.render_scene` with no objects), with ``person``-like and ``car``-like cut-outs of demo
scenes standing upright on the ground. Views sit on an arc in front of the open side, looking in; query views lie
between the mapped ones and are never mapped. Every surface is a plane, so each view is an exact composition of
homographies (drawn far to near), and its label map, hence its class masks, is exact as well.

World frame: ``x`` right, ``y`` into the courtyard, ``z`` up, metres. Poses are COLMAP's ``cam_from_world``
(``x_cam = R x_world + t``); the intrinsics ``K`` use semavoid's pixel convention (pixel centres at integers).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..data.synthetic import SceneConfig, render_scene

__all__ = ["MultiViewConfig", "MultiViewScene", "render_multiview_scene"]

_UP = np.array([0.0, 0.0, 1.0])
_SIZE = {"person": (1.8, None), "car": (None, 3.6)}  # height or length in metres; the other side follows the crop


@dataclass(frozen=True)
class MultiViewConfig:
    """Parameters of :func:`render_multiview_scene`.

    Attributes:
        views: mapped views on the arc.
        queries: held-out views between them (localisation queries).
        height, width: view size in pixels.
        fov: horizontal field of view in degrees.
        people, cars: objects standing in the courtyard.
        arc: the arc's angular span in degrees.
        distance: the arc's radius in metres (about the courtyard's centre; each view's is jittered by 0.5 m).
        texels_per_metre: resolution of the wall and ground textures.
        noise: standard deviation of the per-view pixel noise (in [0, 1] units, as the demo scenes').
        supersample: samples per pixel side: each view is rendered ``supersample`` times larger and averaged down,
            as a camera pixel integrates the light over its area. Far walls are seen at 2-3 texels per pixel, and a
            single bilinear sample per pixel aliases them: their texture, hence their keypoints, then change from
            view to view. 1 = one sample per pixel.
    """

    views: int = 24
    queries: int = 4
    height: int = 144
    width: int = 192
    fov: float = 60.0
    people: int = 4
    cars: int = 2
    arc: float = 50.0
    distance: float = 9.0
    texels_per_metre: float = 32.0
    noise: float = 0.01
    supersample: int = 3


@dataclass
class MultiViewScene:
    """Views of one scene with exact labels and cameras.

    Attributes:
        names: view file names (``view_000.png``...; queries ``query_000.png``...).
        images: ``(H,W,3)`` uint8 RGB per view.
        labels: ``(H,W)`` uint8 per view (0 = background, i = ``CLASSES[i-1]``).
        K: ``(3,3)`` intrinsics shared by every view, semavoid's pixel convention (pixel centres at integers).
        rotations: ``(3,3)`` ``cam_from_world`` rotation per view.
        translations: ``(3,)`` ``cam_from_world`` translation per view.
        is_query: whether each view is a held-out query.
        surfaces: ``(H,W)`` int16 per view, the index of the plane seen at each pixel centre (-1: the sky).
        homographies: ``(P,3,3)`` per view, pixel-from-texel homography of each plane: a pixel of view ``a`` on plane
            ``p`` lies at ``homographies[b][p] @ inv(homographies[a][p])`` of view ``b`` (:mod:`semavoid.maps.truth`).
    """

    names: list[str]
    images: list[np.ndarray]
    labels: list[np.ndarray]
    K: np.ndarray
    rotations: list[np.ndarray]
    translations: list[np.ndarray]
    is_query: list[bool] = field(default_factory=list)
    surfaces: list[np.ndarray] = field(default_factory=list)
    homographies: list[np.ndarray] = field(default_factory=list)

    def centre(self, i: int) -> np.ndarray:
        """Camera centre of view ``i`` in world coordinates, ``-R^T t``."""
        return -self.rotations[i].T @ self.translations[i]


@dataclass
class _Plane:
    """A textured rectangle: texel ``(u, v)`` (centres at integers) lies at ``origin + u/res * u_axis + v/res *
    v_axis``; ``alpha`` marks its opaque texels."""

    origin: np.ndarray
    u_axis: np.ndarray
    v_axis: np.ndarray
    res: float
    texture: np.ndarray
    labels: np.ndarray
    alpha: np.ndarray

    def corners(self) -> np.ndarray:
        h, w = self.labels.shape
        uv = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], np.float64)
        return self.origin + (uv[:, :1] * self.u_axis + uv[:, 1:] * self.v_axis) / self.res

    def homography(self, K: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Image pixel from texel, ``(3,3)``."""
        cols = np.stack([R @ self.u_axis / self.res, R @ self.v_axis / self.res, R @ self.origin + t], axis=1)
        return K @ cols


def _surface(seed: tuple[int, ...], origin, u_axis, v_axis, size_m: tuple[float, float], res: float) -> _Plane:
    """A wall or the ground: demo background clutter (no objects), ``size_m = (width, height)`` metres."""
    w, h = (int(round(s * res)) for s in size_m)
    clutter = max(int(10 * w * h / 128**2), 10)  # the demo scenes' clutter density
    img, labels = render_scene(seed, SceneConfig(height=h, width=w, clutter=clutter, objects=(0, 0)))
    return _Plane(np.asarray(origin, float), np.asarray(u_axis, float), np.asarray(v_axis, float), res, img, labels,
                  np.ones((h, w), bool))  # fmt: skip


def _standing(seed: tuple[int, ...], cls: str, x: float, y: float, yaw: float) -> _Plane:
    """A demo object cut out of a demo scene, standing on the ground at ``(x, y)`` and turned by ``yaw``."""
    cfg = SceneConfig(height=128, width=128 if cls == "person" else 192, objects=(1, 1), classes=(cls,),
                      scale=(0.5, 0.6) if cls == "person" else (0.45, 0.55))  # fmt: skip
    img, labels = render_scene(seed, cfg)
    ys, xs = np.nonzero(labels)
    if len(ys) == 0:  # an object drawn off the canvas: nothing stands here
        ys, xs = np.array([0]), np.array([0])
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    img, labels = img[y0:y1, x0:x1], labels[y0:y1, x0:x1]
    height_m, length_m = _SIZE[cls]
    res = labels.shape[0] / height_m if height_m else labels.shape[1] / length_m
    u_axis = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    width_m = labels.shape[1] / res
    origin = np.array([x, y, 0.0]) - u_axis * width_m / 2 + _UP * labels.shape[0] / res
    return _Plane(origin, u_axis, -_UP, res, img, labels, labels > 0)


def _layout(seed: int, cfg: MultiViewConfig) -> list[_Plane]:
    """The courtyard: ground 8 x 8 m, walls 3 m high on three sides, objects inside."""
    r = cfg.texels_per_metre
    planes = [
        _surface((seed, 0), (-4, 8, 0), (1, 0, 0), (0, -1, 0), (8, 8), r),  # ground, rows towards the views
        _surface((seed, 1), (-4, 8, 3), (1, 0, 0), (0, 0, -1), (8, 3), r),  # back wall
        _surface((seed, 2), (-4, 0, 3), (0, 1, 0), (0, 0, -1), (8, 3), r),  # left wall
        _surface((seed, 3), (4, 8, 3), (0, -1, 0), (0, 0, -1), (8, 3), r),  # right wall
    ]
    rng = np.random.default_rng((seed, 4))
    kinds = ["person"] * cfg.people + ["car"] * cfg.cars
    # spots on a jittered grid, so objects stand apart and never intersect
    spots = [(x, y) for y in (2.5, 4.5, 6.5) for x in (-2.5, -0.8, 0.9, 2.6)]
    order = rng.permutation(len(spots))[: len(kinds)]
    for i, (kind, spot) in enumerate(zip(kinds, order)):
        x, y = spots[spot]
        x, y = x + rng.uniform(-0.3, 0.3), y + rng.uniform(-0.3, 0.3)
        planes.append(_standing((seed, 5, i), kind, x, y, float(rng.uniform(-0.4, 0.4))))
    return planes


def _look_at(centre: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``cam_from_world`` (R, t) of a camera at ``centre`` looking at ``target``, image rows pointing down."""
    forward = (target - centre) / np.linalg.norm(target - centre)
    right = np.cross(forward, _UP)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    R = np.stack([right, down, forward])
    return R, -R @ centre


def _render(planes: list[_Plane], K: np.ndarray, R: np.ndarray, t: np.ndarray, hw: tuple[int, int], ss: int = 1):
    """One view: planes drawn far to near (the layout has no interpenetrating surfaces), ``ss x ss`` samples per
    pixel averaged (the label of a pixel is its centre sample's, hence ``ss`` odd); returns the image, the labels
    and the index of the plane seen at each pixel (-1: the sky)."""
    if ss > 1:
        # pixel centres at integers: pixel x of the view covers samples ss*x .. ss*x + ss-1, centred on ss*x + (ss-1)/2
        up = np.array([[ss, 0, (ss - 1) / 2], [0, ss, (ss - 1) / 2], [0, 0, 1]])
        image, labels, surface = _render(planes, up @ K, R, t, (hw[0] * ss, hw[1] * ss))
        c = (ss - 1) // 2
        image = cv2.resize(image, (hw[1], hw[0]), interpolation=cv2.INTER_AREA)
        return image, labels[c::ss, c::ss], surface[c::ss, c::ss]
    h, w = hw
    image = np.full((h, w, 3), 0.6, np.float32)  # a flat sky: no texture, no keypoints
    labels = np.zeros((h, w), np.uint8)
    surface = np.full((h, w), -1, np.int16)
    centre = -R.T @ t
    depth = [np.linalg.norm(p.corners().mean(0) - centre) for p in planes]
    for i in np.argsort(depth)[::-1]:
        p = planes[i]
        if np.any((p.corners() @ R.T + t)[:, 2] <= 0.1):
            raise ValueError("a surface of the scene lies behind a view: the arc is too close to the courtyard")
        H = p.homography(K, R, t)
        cover = cv2.warpPerspective(p.alpha.astype(np.float32), H, (w, h), flags=cv2.INTER_LINEAR) > 0.5
        tex = cv2.warpPerspective(p.texture, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        lab = cv2.warpPerspective(p.labels, H, (w, h), flags=cv2.INTER_NEAREST)
        image[cover] = tex[cover]
        labels[cover] = lab[cover]
        surface[cover] = i
    return image, labels, surface


def render_multiview_scene(seed: int = 0, cfg: MultiViewConfig = MultiViewConfig()) -> MultiViewScene:
    """Render the mapped views and the query views of one courtyard, deterministically from ``seed``.

    Args:
        seed: the scene (layout, textures, noise).
        cfg: views, image size, objects.

    Returns:
        a :class:`MultiViewScene`: mapped views first (in arc order, so ``pairs=sequential`` suits them), then the
        queries.
    """
    if cfg.views < 2 or cfg.queries < 0:
        raise ValueError(f"need at least 2 views and no negative query count, got {cfg.views}, {cfg.queries}")
    if cfg.supersample < 1 or cfg.supersample % 2 == 0:
        raise ValueError(
            f"supersample must be odd and >= 1 (a pixel's label is its centre sample), got {cfg.supersample}"
        )
    planes = _layout(seed, cfg)
    f = cfg.width / 2 / np.tan(np.radians(cfg.fov) / 2)
    K = np.array([[f, 0, (cfg.width - 1) / 2], [0, f, (cfg.height - 1) / 2], [0, 0, 1]])
    rng = np.random.default_rng((seed, 6))
    half = np.radians(cfg.arc) / 2
    mapped = np.linspace(-half, half, cfg.views)
    step = mapped[1] - mapped[0]
    queries = mapped[:-1][np.linspace(0, cfg.views - 2, cfg.queries).round().astype(int)] + step / 2
    scene = MultiViewScene([], [], [], K, [], [])
    for j, angle in enumerate(np.concatenate([mapped, queries])):
        query = j >= cfg.views
        radius, height = cfg.distance + rng.uniform(-0.5, 0.5), 2.0 + rng.uniform(-0.4, 0.4)
        centre = np.array([radius * np.sin(angle), 4.0 - radius * np.cos(angle), height])
        target = np.array([rng.uniform(-0.5, 0.5), 4.5 + rng.uniform(-0.5, 0.5), 0.8])
        R, t = _look_at(centre, target)
        img, labels, surface = _render(planes, K, R, t, (cfg.height, cfg.width), cfg.supersample)
        img = img + np.random.default_rng((seed, 7, j)).normal(0, cfg.noise, img.shape).astype(np.float32)
        scene.names.append(f"query_{j - cfg.views:03d}.png" if query else f"view_{j:03d}.png")
        scene.images.append((np.clip(img, 0, 1) * 255).round().astype(np.uint8))
        scene.labels.append(labels)
        scene.rotations.append(R)
        scene.translations.append(t)
        scene.is_query.append(bool(query))
        scene.surfaces.append(surface)
        scene.homographies.append(np.stack([p.homography(K, R, t) for p in planes]))
    return scene
