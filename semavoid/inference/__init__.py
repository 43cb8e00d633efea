"""Inference: detect keypoints on a folder of images and write hloc-layout feature files."""

from .detect import DetectionReport, detect_folder, list_images, read_oriented_rgb

__all__ = ["DetectionReport", "detect_folder", "list_images", "read_oriented_rgb"]
