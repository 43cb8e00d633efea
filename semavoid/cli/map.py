"""``semavoid-map``: a COLMAP map of a folder of images with any feature method of ``semavoid-eval``.

semavoid-map images=DIR features=demo_student output=OUT
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from ..errors import ConfigError, DataError, SemavoidError
from ..pipelines.map import make_map
from ..utils import require
from .common import report_and_exit, run_app

__all__ = ["main"]


@hydra.main(version_base="1.3", config_path="../conf", config_name="map")
def _hydra_main(cfg: DictConfig) -> None:
    try:
        if cfg.get("features") is None:
            raise ConfigError("set features=NAME, a conf/features method (e.g. features=demo_student)")
        require("pycolmap", "semavoid-map")  # before the features are extracted
        summary = make_map(cfg)
        if "failure" in summary:
            raise DataError(summary["failure"])
        print(
            f"registered {summary['registered']}/{summary['images']} images, {summary['points3D']} points, "
            f"reprojection error {summary['reprojection_error']:.3f} px; wrote {cfg.output}/sparse/0 and summary.json"
        )
    except SemavoidError as exc:
        report_and_exit("semavoid-map", exc)


def main() -> None:
    """Console-script entry point."""
    run_app("semavoid-map", _hydra_main)


if __name__ == "__main__":
    main()
