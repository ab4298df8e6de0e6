"""What a mapped FMU variable's causality allows: the one rule `fmu check` and the mapping
template share."""

from __future__ import annotations


def settable_at_start(variable) -> bool:
    """A parameter, or a variable whose start value the FMU takes (initial exact or approx)."""
    if variable.causality in ("parameter", "input"):
        return True
    return variable.causality in ("output", "local") and variable.initial in ("exact", "approx") \
        and variable.variability != "constant"
