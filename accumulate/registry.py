"""Methods looked up by name: one helper for the estimator and corrector tables."""
from __future__ import annotations


def build(registry: dict, name: str, what: str, **options):
    """Build ``registry[name](**options)`` and stamp its ``name``; unknown names list the choices."""
    try:
        factory = registry[name]
    except KeyError:
        raise ValueError(f"unknown {what} {name!r}; choose from {', '.join(registry)}") from None
    obj = factory(**options)
    obj.name = name
    return obj
