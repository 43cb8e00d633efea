"""Extracted features cached in an HDF5 file in hloc's layout, so re-evaluation never re-extracts.

Layout: one group per image name (``seq/1.ppm`` nests as in hloc) holding ``keypoints`` (N,2) x,y pixels,
``scores`` (N,), ``descriptors`` (D,N) and ``image_size`` (W,H). The file's attribute
``semavoid_identity`` (JSON) records the extractor's settings: opening a cache made with other settings fails
instead of silently mixing features. A group is marked complete only after all its datasets are written, so a run
killed mid-write redoes that one image and keeps the rest.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..errors import ConfigError, DataError
from ..features import Extractor, Features

log = logging.getLogger("semavoid.eval")

__all__ = ["FeatureCache", "read_features", "write_features", "is_complete"]

_DONE = "semavoid_complete"


def read_features(group: h5py.Group) -> Features:
    """The :class:`Features` stored in one hloc-layout group."""
    return Features(group["keypoints"][()], group["scores"][()], group["descriptors"][()])


def write_features(
    f: h5py.File, name: str, feats: Features, image_size: tuple[int, int], attrs: Mapping[str, Any] | None = None
) -> None:
    """Write one image's group (replacing an existing one) and flush; marked complete only once fully written.

    Args:
        f: an open HDF5 file.
        name: the image name (``a/b.jpg`` nests groups, as in hloc).
        feats: the features.
        image_size: ``(W, H)`` of the image the keypoints refer to.
        attrs: extra group attributes.
    """
    if name in f:  # an incomplete group from an interrupted run, or a replaced image
        del f[name]
    g = f.create_group(name)
    g.create_dataset("keypoints", data=feats.keypoints)
    g.create_dataset("scores", data=feats.scores)
    g.create_dataset("descriptors", data=feats.descriptors)
    g.create_dataset("image_size", data=np.array(image_size))  # a dataset, as hloc writes and reads it
    for k, v in (attrs or {}).items():
        g.attrs[k] = v
    g.attrs[_DONE] = True
    f.flush()


def is_complete(f: h5py.File, name: str) -> bool:
    """Whether ``name`` has a fully written group in ``f``."""
    return name in f and isinstance(f[name], h5py.Group) and bool(f[name].attrs.get(_DONE, False))


class FeatureCache:
    """Get features by image name, extracting and storing them on a miss.

    Args:
        path: the ``.h5`` file (``None``: no cache, always extract).
        extractor: what makes features; needs ``identity()``.
        mode: ``"reuse"`` (default), or ``"overwrite"`` (start the file afresh).
    """

    def __init__(self, path: str | Path | None, extractor: Extractor, mode: str = "reuse"):
        if mode not in ("reuse", "overwrite"):
            raise ConfigError(f"cache mode must be 'reuse' or 'overwrite', got {mode!r}")
        self.extractor = extractor
        self.identity = json.dumps(extractor.identity(), sort_keys=True, default=str)
        self.extracted = self.reused = 0
        self._sizes: dict[str, tuple[int, int]] = {}
        self._file: h5py.File | None = None
        self.path = None if path is None else Path(path)
        self._mode = mode
        self._opened = False

    def _open(self) -> h5py.File | None:
        """Open on first use, so a run that fails its checks before extracting leaves no file behind."""
        if self._opened or self.path is None:
            return self._file
        self._opened = True
        path = self.path
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            f = h5py.File(path, "w" if self._mode == "overwrite" else "a")
        except OSError as exc:
            raise DataError(f"cannot open the feature cache {path}: {exc}. Delete it or set cache=overwrite.") from None
        stored = f.attrs.get("semavoid_identity")
        if stored is None:
            f.attrs["semavoid_identity"] = self.identity
        elif stored != self.identity:
            f.close()
            raise ConfigError(
                f"{path} holds features extracted with other settings:\n  cached: {stored}\n  now:    {self.identity}\n"
                "Use another output directory, or cache=overwrite to replace them."
            )
        self._file = f
        return f

    def _source_key(self, record: Mapping[str, Any]) -> str:
        key = str(record.get("source", ""))
        if getattr(self.extractor, "uses_masks", False) and "mask" in record:
            m = record["mask"]
            m = np.asarray(m() if callable(m) else m, bool)
            key += f"|mask:{m.shape}:{hashlib.sha1(np.packbits(m).tobytes()).hexdigest()}"
        return key

    def get(self, name: str, load_image: Callable[[], np.ndarray], record: Mapping[str, Any] | None = None) -> Features:
        """Features of image ``name``; ``load_image()`` (``(H,W,3)`` uint8 RGB) is called only on a miss.

        ``record["source"]`` (e.g. the file's path, size and mtime, or a render seed) is stored with the features;
        when it changes (another dataset under the same names, an edited file) the image is extracted again. For
        an extractor with ``uses_masks`` (the +SN filter) the mask's digest is part of it.
        """
        record = dict(record or {})
        source = self._source_key(record)
        f = self._open()
        if f is not None and is_complete(f, name):
            if f[name].attrs.get("semavoid_source", "") == source:
                self.reused += 1
                return read_features(f[name])
            log.info("features of %s were extracted from another source; extracting again", name)
        image = load_image()
        feats = self.extractor(image, {"name": name, **record})
        self.extracted += 1
        self._sizes[name] = (image.shape[1], image.shape[0])
        if f is not None:
            write_features(f, name, feats, (image.shape[1], image.shape[0]), {"semavoid_source": source})
        return feats

    def image_size(self, name: str) -> tuple[int, int] | None:
        """``(W, H)`` of an image this cache has features of, or None if unknown."""
        if name in self._sizes:
            return self._sizes[name]
        f = self._open()
        if f is not None and name in f and "image_size" in f[name]:
            w, h = (int(v) for v in f[name]["image_size"][()])
            return w, h
        return None

    def close(self) -> None:
        """Close the file and log how many images were extracted and reused."""
        if self._file is not None:
            self._file.close()
            self._file = None
        log.info("features: %d extracted, %d reused from cache", self.extracted, self.reused)

    def __enter__(self) -> FeatureCache:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
