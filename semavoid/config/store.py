"""The typed schema of the training config in Hydra's ConfigStore.

``conf/config.yaml`` lists ``train_schema`` first in its defaults, so every group file and recipe is merged onto
:class:`~semavoid.config.sections.TrainConfig`: the files hold only what they change, and a key the schema does not
have, a wrong type or a choice outside its Enum fails while Hydra composes, naming the key. Importing
``semavoid.conf`` (what Hydra does to read the packaged configs) registers it.
"""

from __future__ import annotations

from hydra.core.config_store import ConfigStore

from .sections import TrainConfig

__all__ = ["SCHEMAS", "register_schemas"]

SCHEMAS: dict[str, type] = {"train_schema": TrainConfig}  # ConfigStore name -> dataclass


def register_schemas() -> None:
    """Store every schema of :data:`SCHEMAS` in Hydra's ConfigStore (again is harmless)."""
    store = ConfigStore.instance()
    for name, node in SCHEMAS.items():
        store.store(name=name, node=node, provider="semavoid")
