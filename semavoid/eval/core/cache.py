"""Extracted features cached in an HDF5 file in hloc's layout (:mod:`semavoid.features.h5`), so re-evaluation never
re-extracts: opening a cache made with other settings fails instead of silently mixing features."""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ...errors import ConfigError
from ...features import Extractor, Features
from ...features.h5 import identity_json, is_complete, open_features, read_features, write_features

log = logging.getLogger("semavoid.eval")

__all__ = ["FeatureCache"]


class FeatureCache:
    """Get features by image name, extracting and storing them on a miss.

    Args:
        path: the ``.h5`` file (``None``: no cache, always extract).
        extractor: what makes features; needs ``identity()``.
        mode: ``"reuse"`` (default), or ``"overwrite"`` (start the file afresh).
    """

    def __init__(
        self,
        path: str | Path | None,
        extractor: Extractor,
        mode: str = "reuse",
        hint: str = "use another output directory, or cache=overwrite to replace them",
    ):
        if mode not in ("reuse", "overwrite"):
            raise ConfigError(f"cache mode must be 'reuse' or 'overwrite', got {mode!r}")
        self.extractor = extractor
        self.identity = identity_json(extractor.identity())
        self.extracted = self.reused = 0
        self._sizes: dict[str, tuple[int, int]] = {}
        self._file: h5py.File | None = None
        self.path = None if path is None else Path(path)
        self._mode = mode
        self._hint = hint  # what the refusal of a file made with other settings tells the user to do
        self._opened = False

    def _open(self) -> h5py.File | None:
        """Open on first use, so a run that fails its checks before extracting leaves no file behind."""
        if self._opened or self.path is None:
            return self._file
        self._opened = True
        self._file = open_features(
            self.path,
            self.identity,
            overwrite=self._mode == "overwrite",
            hint=self._hint,
        )
        return self._file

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
