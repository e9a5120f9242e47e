"""The user interface: the command line (:mod:`~adcpkit.ui.cli`) and the notebook widgets
(:mod:`~adcpkit.ui.widgets`)."""

from adcpkit._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {"main": "cli"}, submodules=("cli", "widgets"))
