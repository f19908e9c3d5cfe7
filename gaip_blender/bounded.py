"""Checks for numeric settings (a card's fusion block, a command's flags): the value as a float within its
bounds, or a ValueError that names the setting and the bounds."""


def number_in(value, what, lo, hi):
    """value as a float in [lo, hi]; a bool, a non-number or one outside is refused."""
    if isinstance(value, bool):
        raise ValueError(f"{what} must be a number in {lo:g}..{hi:g}, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number in {lo:g}..{hi:g}, got {value!r}") from None
    if not lo <= out <= hi:
        raise ValueError(f"{what} must be in {lo:g}..{hi:g}, got {out:g}")
    return out


def positive_up_to(value, what, hi):
    """value as a float in (0, hi]."""
    out = number_in(value, what, 0.0, hi)
    if out == 0.0:
        raise ValueError(f"{what} must be above 0")
    return out
