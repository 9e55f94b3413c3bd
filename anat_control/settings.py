"""Building the settings dataclasses (arm, scenario, law) from YAML or JSON mappings."""
from __future__ import annotations

from dataclasses import fields


def check_known_keys(cls, values: dict, what: str) -> None:
    """Refuse, by name, keys of ``values`` that are not fields of the dataclass ``cls``."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f'unknown {what}(s) {unknown}; known: {sorted(known)}')
