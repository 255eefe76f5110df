"""The version of :mod:`invariant_sets` (independent of any package that uses it)."""

__all__ = ["__version__"]

__version__ = "0.1.0"
