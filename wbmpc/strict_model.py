"""The base of every validated schema of wbmpc (robot specs and task configs).

Unknown keys are errors, NaN and infinities are rejected (pydantic accepts them by default),
and validated values are immutable.
"""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ConfigDict

__all__ = ["StrictModel", "model_from_yaml"]


class StrictModel(BaseModel):
    """A pydantic model that forbids unknown keys and non-finite numbers, and is frozen."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


Model = TypeVar("Model", bound=BaseModel)


def model_from_yaml(path: Path, model: type[Model], error: type[Exception], what: str) -> Model:
    """``model`` validated from the YAML file ``path`` (``what`` names it in messages: "a robot
    spec"); an ``OSError`` reading it propagates.

    Raises:
        error: the file is not YAML, not a mapping, or not valid, one ``FILE: field: problem``
            line per problem.
    """
    import yaml
    from pydantic import ValidationError

    try:
        raw = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as err:
        raise error(f"{path}: malformed YAML: {err}") from err
    if not isinstance(raw, dict):
        raise error(f"{path}: {what} must be a mapping")
    try:
        return model.model_validate(raw)
    except ValidationError as err:
        raise error("\n".join(f"{path}: {'.'.join(str(p) for p in e['loc'])}: {e['msg']}"
                               for e in err.errors())) from err
