"""Scene parameters as netCDF global attributes.

CF (section 2.3) allows letters, digits and underscores in names, so the parameter
``model.polarity.mode`` is written as the attribute ``model_polarity_mode``. Files
written before that carry the dotted names: :func:`read_param` reads either, so every
reader (analysis, plotting, ``cells.file``) keeps working on old outputs."""
from __future__ import annotations


def param_attr(key: str) -> str:
    """``"model.alpha"`` -> ``"model_alpha"``."""
    return key.replace(".", "_")


def read_param(attrs, key: str, default=None):
    """The value of parameter ``key`` (dotted) in ``attrs`` (``ds.attrs`` of xarray, or
    any mapping), under its CF name or the dotted one of older files."""
    for name in (param_attr(key), key):
        if name in attrs:
            return attrs[name]
    return default


def has_param(attrs, key: str) -> bool:
    return param_attr(key) in attrs or key in attrs
