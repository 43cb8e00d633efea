"""The packaged Hydra configs; importing this package registers their typed schema (:mod:`semavoid.config.store`)."""

from ..config.store import register_schemas

register_schemas()
