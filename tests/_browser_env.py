"""What the browser test (tests/test_browser.py) needs, and the notebooks it runs: shared with
the nbval test of tests/test_notebooks.py, which leaves those notebooks to it where it runs."""

from __future__ import annotations

import os
import shutil

#: The notebooks the browser test runs as committed (Run > Run All Cells in JupyterLab, failing
#: on any error or stderr output), in this order.
BROWSER_NOTEBOOKS = ("01_load_and_heading", "02_bottom_track", "03_water_track", "04_final_rotation",
                     "05_offset_and_depth", "06_calibration_history")
CHROMIUM = os.environ.get("ADCPKIT_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"


def browser_skip_reason() -> str | None:
    """Why the browser test cannot run here (one line), or None when it runs."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install -e '.[test]')"
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        return f"no chromium at {CHROMIUM} (apt-get install chromium, or set ADCPKIT_CHROMIUM)"
    try:
        import jupyterlab  # noqa: F401
    except ImportError:
        return "jupyterlab is not installed (pip install -e '.[notebook]')"
    return None
