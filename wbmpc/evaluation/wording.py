"""Wording of counts in messages and reports: "1 trial", "2 trials", "0 regressions"."""

from __future__ import annotations

__all__ = ["counted"]

_IRREGULAR = {"trajectory": "trajectories", "summary": "summaries", "gate miss": "gate misses"}


def counted(n: int, noun: str) -> str:
    """``n`` and ``noun``, plural unless ``n`` is 1 (``counted(1, "trajectory")`` is
    ``"1 trajectory"``, ``counted(3, "trajectory")`` ``"3 trajectories"``)."""
    if n == 1:
        return f"1 {noun}"
    return f"{n} {_IRREGULAR.get(noun, noun + 's')}"
