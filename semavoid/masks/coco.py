"""Masks from COCO instance annotations (``instances_*.json``), rasterised with pycocotools."""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO

from ..errors import DataError, MissingResourceError
from .base import MaskSource, register_mask_source

__all__ = ["CocoMaskSource"]

REQUIRED_KEYS = ("images", "annotations", "categories")
WHERE_FROM = (
    "COCO 2017 annotations come from annotations_trainval2017.zip "
    "(http://images.cocodataset.org/annotations/annotations_trainval2017.zip, see https://cocodataset.org/#download): "
    "use annotations/instances_train2017.json (train) and annotations/instances_val2017.json (val)"
)


def load_instances(path: Path) -> tuple[dict, tuple[int, int]]:
    """The parsed instances json at ``path`` and the file's (size, mtime_ns) read just before it.

    A missing file or a non-COCO file fails with a readable message.
    """
    if not path.is_file():
        raise MissingResourceError(f"COCO annotation file not found: {path}. {WHERE_FROM}")
    st = path.stat()  # before reading: an index cached from this source names the file as it was read
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path} is not a COCO instances file: not valid JSON ({exc})") from None
    if not isinstance(data, dict) or any(k not in data for k in REQUIRED_KEYS):
        found = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise DataError(f"{path} is not a COCO instances file: it needs the keys {list(REQUIRED_KEYS)}, found {found}")
    return data, (st.st_size, st.st_mtime_ns)


@register_mask_source("coco")
class CocoMaskSource(MaskSource):
    """The union of the avoided categories' instance masks, from a COCO instances json.

    Polygons and RLE (compressed or uncompressed) are rasterised by pycocotools (``COCO.annToRLE``), so a mask is
    exactly the union of ``COCO.annToMask`` over the image's annotations of the avoided categories.

    Records are ``{"image_id": int, "height": int, "width": int, "name": file_name}`` (see :meth:`records`).

    Args:
        annotations: path of the instances json (e.g. ``annotations/instances_train2017.json``).
        avoid: category names to avoid (``class_names`` lists them all).
        dilate: margin in pixels.
        include_crowd: count ``iscrowd=1`` regions as the class (a crowd of people is still people).
    """

    def __init__(
        self,
        annotations: str | Path,
        avoid: Sequence[str],
        dilate: int = 0,
        include_crowd: bool = True,
    ):
        self.annotations = Path(annotations)
        data, self.file_stamp = load_instances(self.annotations)
        self.coco = COCO()
        self.coco.dataset = data
        with contextlib.redirect_stdout(io.StringIO()):  # createIndex prints progress lines for every load
            self.coco.createIndex()
        cats = sorted(data["categories"], key=lambda c: c["id"])
        self._names = tuple(dict.fromkeys(str(c["name"]) for c in cats))
        self._cat_ids: dict[str, list[int]] = {}
        for c in cats:
            self._cat_ids.setdefault(str(c["name"]), []).append(int(c["id"]))
        super().__init__(avoid, dilate)  # validates avoid against class_names, so the names come first
        self.include_crowd = bool(include_crowd)
        self._avoid_ids = {i for a in self.avoid for i in self._cat_ids[a]}
        self._compact: dict[int, tuple[tuple[int, int], dict | None]] | None = None

    def keep_only(self, image_ids: Iterable[int]) -> None:
        """Keep just the merged avoided-class RLE of ``image_ids`` and drop the parsed json.

        The train2017 json is several GB as Python objects, and every DataLoader worker (and DDP process) would
        hold its own copy; the RLEs of the indexed images are a small fraction of that. Masks are unchanged.
        """
        compact = {}
        for i in (int(x) for x in image_ids):
            rles = self._avoided_rles(i)
            compact[i] = (self._image_shape(i), mask_utils.merge(rles, intersect=0) if rles else None)
        self._compact, self.coco = compact, None

    @property
    def class_names(self) -> tuple[str, ...]:
        return self._names

    def identity_value(self, name: str, value: Any) -> Any:
        """``annotations`` as an absolute path."""
        return str(self.annotations.resolve()) if name == "annotations" else super().identity_value(name, value)

    def identity_extra(self) -> dict[str, Any]:
        """The annotation file's size and mtime when it was read (an edit in place is another source) and the
        avoided category ids."""
        size, mtime_ns = self.file_stamp
        classes = {a: self._cat_ids[a] for a in self.avoid}
        return {"annotations_size": size, "annotations_mtime_ns": mtime_ns, "classes": classes}

    def records(self) -> list[dict]:
        """The record of every image in the json, sorted by image id."""
        if self.coco is None:
            raise DataError("records() needs the full annotations; it was called after keep_only()")
        return [
            {"image_id": int(im["id"]), "height": int(im["height"]), "width": int(im["width"]), "name": im["file_name"]}
            for im in sorted(self.coco.dataset["images"], key=lambda im: im["id"])
        ]

    def _avoided_anns(self, image_id: int) -> list[dict]:
        """The avoided annotations of ``image_id`` (crowd regions only with include_crowd)."""
        return [
            ann
            for ann in self.coco.imgToAnns.get(image_id, [])
            if ann["category_id"] in self._avoid_ids and not (ann.get("iscrowd", 0) and not self.include_crowd)
        ]

    def _avoided_rles(self, image_id: int) -> list[dict]:
        """Compressed RLEs of the avoided annotations of ``image_id`` (crowd regions only with include_crowd)."""
        rles = []
        for ann in self._avoided_anns(image_id):
            try:
                rles.append(self.coco.annToRLE(ann))
            except (KeyError, TypeError, ValueError, IndexError) as exc:
                raise DataError(
                    f"annotation {ann.get('id')} of image {image_id} in {self.annotations} has an unusable "
                    f"segmentation ({type(exc).__name__}: {exc})"
                ) from None
        return rles

    def _image_shape(self, image_id: int) -> tuple[int, int]:
        if self._compact is not None:
            if image_id not in self._compact:
                raise DataError(f"image id {image_id} is not among the images kept from {self.annotations}")
            return self._compact[image_id][0]
        if image_id not in self.coco.imgs:
            raise DataError(f"image id {image_id} is not in {self.annotations}")
        im = self.coco.imgs[image_id]
        return int(im["height"]), int(im["width"])

    def class_mask(self, record: Mapping[str, Any]) -> np.ndarray:
        image_id = int(record["image_id"])
        shape = (int(record["height"]), int(record["width"]))
        if self._image_shape(image_id) != shape:
            raise DataError(
                f"record of image {image_id} is {shape}, {self.annotations} says {self._image_shape(image_id)}"
            )
        merged = self._merged_rle(image_id)
        # merging the RLEs before decoding gives the union in one decode (same pixels as OR-ing annToMask)
        return np.zeros(shape, bool) if merged is None else mask_utils.decode(merged).astype(bool)

    def _merged_rle(self, image_id: int) -> dict | None:
        if self._compact is not None:
            self._image_shape(image_id)  # raises for an image that was not kept
            return self._compact[image_id][1]
        rles = self._avoided_rles(image_id)
        return mask_utils.merge(rles, intersect=0) if rles else None

    def class_fraction(self, image_id: int) -> float:
        """Fraction of the pixels of ``image_id`` covered by the avoided classes (undilated, overlaps counted once)."""
        h, w = self._image_shape(int(image_id))
        merged = self._merged_rle(int(image_id))
        # the area of the merged RLE is computed on the run lengths, without decoding a full-size mask
        return 0.0 if merged is None else float(mask_utils.area(merged)) / float(h * w)

    def has_instance(self, image_id: int) -> bool:
        """Whether ``image_id`` has an annotation of an avoided class (a crowd only with include_crowd)."""
        if self.coco is None:
            raise DataError("has_instance() needs the full annotations; it was called after keep_only()")
        return bool(self._avoided_anns(int(image_id)))
