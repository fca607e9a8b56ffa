"""Where a stroke was given up: the spans of a trial in which the end effector left its
reference while a hard constraint held it.

A scored pose at time ``t_i`` is *blocked* when its position error exceeds the tolerance
[m] and an MPC update in ``(t_i - window, t_i]`` had an active hard-constraint row
(:attr:`~wbmpc.control.Plan.active_constraints`). Consecutive blocked poses form a
:class:`BlockedSpan`, named by the row that bound most often in its updates (what it kept
apart, e.g. ``"FOREARM / board"``).
"""

from __future__ import annotations

from collections import Counter
from typing import NamedTuple

import numpy as np

__all__ = ["BlockedSpan", "blocked_spans", "blocked_metrics", "BLOCKED_TOLERANCE"]

#: Position error [m] above which a pose held by a constraint counts as blocked.
BLOCKED_TOLERANCE = 0.01


class BlockedSpan(NamedTuple):
    """One span of blocked poses: its first and last pose times [s] and what held it."""

    start_s: float
    end_s: float
    by: str

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def blocked_spans(record_times: np.ndarray, position_errors: np.ndarray,
                  update_times: np.ndarray, active_constraints: np.ndarray,
                  binding: list[str], tolerance: float = BLOCKED_TOLERANCE,
                  window: float = 0.1) -> list[BlockedSpan]:
    """The blocked spans of a trial (module docstring): poses (times [s], errors [m]) against
    its MPC updates (times [s], active rows, binding labels)."""
    record_times, position_errors = np.asarray(record_times), np.asarray(position_errors)
    update_times = np.asarray(update_times, dtype=float)
    active = np.asarray(active_constraints) > 0
    if not len(record_times) or not active.any():
        return []
    active_times = update_times[active]
    # the last active update at or before each pose
    index = np.searchsorted(active_times, record_times, side="right") - 1
    held = (index >= 0) & (record_times - active_times[np.maximum(index, 0)] < window)
    blocked = held & (position_errors > tolerance)
    spans = []
    i = 0
    while i < len(blocked):
        if not blocked[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(blocked) and blocked[j + 1]:
            j += 1
        t0, t1 = float(record_times[i]), float(record_times[j])
        inside = (update_times > t0 - window) & (update_times <= t1) & active
        names = Counter(binding[k] for k in np.flatnonzero(inside) if binding[k])
        spans.append(BlockedSpan(t0, t1, names.most_common(1)[0][0] if names else ""))
        i = j + 1
    return spans


def blocked_metrics(spans: list[BlockedSpan], max_slack: float) -> dict:
    """The record's figures: ``blocked_s`` (total span duration [s]), ``blocked_from_s``,
    ``blocked_to_s``, ``blocked_by`` (the longest span's), ``max_slack_m``."""
    longest = max(spans, key=lambda s: s.duration_s, default=None)
    return {"blocked_s": float(sum(s.duration_s for s in spans)),
            "blocked_from_s": longest.start_s if longest else float("nan"),
            "blocked_to_s": longest.end_s if longest else float("nan"),
            "blocked_by": longest.by if longest else "",
            "max_slack_m": float(max_slack)}
