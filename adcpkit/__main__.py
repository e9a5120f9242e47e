"""``python -m adcpkit``: the command line (:mod:`adcpkit.ui.cli`)."""

from adcpkit.ui.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
