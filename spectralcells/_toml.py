"""The TOML reader: ``tomllib`` from Python 3.11 on, the ``tomli`` backport on 3.10.

Both have the same API (``loads``, ``TOMLDecodeError``), so every module imports
``from ._toml import tomllib`` and never asks which one it got."""
try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: setup.cfg installs tomli there
    import tomli as tomllib

__all__ = ["tomllib"]
