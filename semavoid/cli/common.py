"""What every semavoid command shares: writable-output checks and one-line error reports."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from hydra.utils import instantiate

from ..errors import ConfigError, SemavoidError

__all__ = ["ensure_writable", "instantiate_config", "one_line", "report_and_exit"]


def instantiate_config(node: Any) -> Any:
    """Hydra's ``instantiate``, re-raising semavoid's own errors unwrapped so the CLIs report them in one line."""
    try:
        return instantiate(node)
    except Exception as exc:
        cause: BaseException | None = exc
        while cause is not None and not isinstance(cause, SemavoidError):
            cause = cause.__cause__ or cause.__context__
        if cause is not None:
            raise cause from None
        raise


def ensure_writable(out_dir: Path) -> None:
    """Create ``out_dir`` and prove it is writable now, not after hours of work when the first file is written."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".semavoid_write_check"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(
            f"cannot write to the output directory {out_dir} ({exc.strerror or exc}); "
            "set hydra.run.dir (or paths.output_dir) to a writable folder"
        ) from None


def one_line(exc: BaseException) -> str:
    """The error's own message; for one re-raised from a DataLoader worker, the last line of the worker's traceback."""
    text = str(exc).strip()
    if "Original Traceback" in text:
        last = text.splitlines()[-1]
        text = last.split(": ", 1)[1] if ": " in last else last
    return text


def report_and_exit(prog: str, exc: SemavoidError) -> None:
    """Print ``<prog>: error: <message>`` (no traceback wall: our errors say what is wrong) and exit with 2."""
    print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
    sys.exit(2)
