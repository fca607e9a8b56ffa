"""The base of every validated schema of wbmpc (robot specs and task configs).

Unknown keys are errors, NaN and infinities are rejected (pydantic accepts them by default),
and validated values are immutable.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

__all__ = ["StrictModel"]


class StrictModel(BaseModel):
    """A pydantic model that forbids unknown keys and non-finite numbers, and is frozen."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
