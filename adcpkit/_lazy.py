"""Lazy public names of a package (after scientific-python's SPEC 1, ``lazy_loader``).

A package ``__init__`` declares which submodule defines each public name; the submodule is
imported on first attribute access, so that ``import adcpkit`` and the command line start fast
and a subpackage's ``__init__`` stays a table of contents.
"""

from __future__ import annotations

import importlib


def attach(package: str, names: dict[str, str], submodules: tuple[str, ...] = ()):
    """``__getattr__``, ``__dir__`` and ``__all__`` for `package`.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : dict of str to str
        Public name -> submodule (relative to `package`) that defines it.
    submodules : tuple of str
        Submodules that are public names themselves (``adcpkit.stages.heading``).

    Returns
    -------
    (__getattr__, __dir__, __all__)
    """
    all_names = sorted(set(names) | set(submodules))

    def __getattr__(name: str):
        if name in names:
            module = importlib.import_module(f"{package}.{names[name]}")
            value = getattr(module, name)
        elif name in submodules:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        import sys

        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return list(all_names)

    return __getattr__, __dir__, all_names
