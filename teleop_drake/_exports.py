"""Lazy re-exports for the package ``__init__`` files (PEP 562 module ``__getattr__``).

A package lists, per submodule, the names it re-exports; a name's submodule is
imported the first time the name is read, so ``import teleop_drake.systems.needle``
does not import every other block (and their scipy and multibody dependencies).
"""

import importlib
import sys

__all__ = ["lazy_exports"]


def lazy_exports(package, exports):
    """The ``__all__``, ``__getattr__`` and ``__dir__`` of a package re-exporting ``exports``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : dict of str to tuple of str
        Submodule name (relative to ``package``) → the public names it gives
        the package. A name may appear once only.

    Returns
    -------
    all_names : list of str
        Every exported name, sorted (the package's ``__all__``).
    getattr_ : callable
        ``__getattr__(name)``: imports the name's submodule, caches the value
        on the package and returns it; ``AttributeError`` for other names.
    dir_ : callable
        ``__dir__()``: the package's globals and the exported names.

    Raises
    ------
    ValueError
        If a name is exported by two submodules.
    """
    owner = {}
    for module, names in exports.items():
        for name in names:
            if name in owner:
                raise ValueError(
                    f"{package}: {name!r} exported by both .{owner[name]} and .{module}"
                )
            owner[name] = module

    def __getattr__(name):
        module = owner.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(owner))

    return sorted(owner), __getattr__, __dir__
