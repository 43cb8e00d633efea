import os

import pytest
import torch

from semavoid.distill import AtomicCheckpointIO


def test_a_failed_save_leaves_the_previous_checkpoint_intact(tmp_path):
    io = AtomicCheckpointIO()
    path = tmp_path / "last.ckpt"
    io.save_checkpoint({"state_dict": {"w": torch.ones(3)}, "global_step": 4}, path)
    before = path.read_bytes()
    # a lambda cannot be pickled: torch.save fails after it started writing, as a crash mid-save would
    with pytest.raises(Exception):  # noqa: B017 - any pickling error
        io.save_checkpoint({"state_dict": {"w": torch.zeros(10_000)}, "hook": lambda: None}, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["last.ckpt"]  # no temporary file left behind
    assert io.load_checkpoint(path)["global_step"] == 4


def test_loading_is_always_weights_only(tmp_path):
    import pickle

    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    path = tmp_path / "evil.ckpt"
    path.write_bytes(pickle.dumps({"x": Evil()}))
    with pytest.raises(pickle.UnpicklingError):
        AtomicCheckpointIO().load_checkpoint(path, weights_only=False)
    assert not marker.exists()
