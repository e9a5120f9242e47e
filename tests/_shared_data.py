"""Where the real instrument files are: ../shared/data beside the checkout (CI has it; a user's
fresh clone does not), or $ADCPKIT_SHARED_DATA."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED = Path(os.environ.get("ADCPKIT_SHARED_DATA",
                             Path(__file__).resolve().parents[2] / "shared" / "data"))


def shared(name: str) -> Path:
    """Path of a real instrument file; skips the test, with the reason, when it is absent."""
    path = SHARED / name
    if not path.is_file():
        pytest.skip(f"real instrument file {name} not found in {SHARED} (../shared/data beside "
                    f"the checkout, or set ADCPKIT_SHARED_DATA)")
    return path
