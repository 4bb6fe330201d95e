"""Base of the learned models' configs (predictor, refiner, residual models).

Each config is a pydantic model with ``extra="forbid"``, like the run config, so every way in -- keyword
arguments, a ``--config`` file, ``--set key=value``, the config stored in a checkpoint -- rejects a misspelt
key by name with the same words (``bogus: Extra inputs are not permitted``, via ``format_validation_error``).
The field names and defaults are the ones the configs had as dataclasses, so configs stored in older
checkpoints still validate.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError

from swarmrt.config.run import ConfigError, format_validation_error


class ModelConfig(BaseModel):
    """A learned model's config: validated on construction, a plain dict in checkpoints. Defaults are
    validated too, so a check that relates two fields (``ddim_steps <= K``) runs when only one is given."""

    model_config = ConfigDict(extra="forbid", validate_default=True)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the fields (tuples stay tuples: ``torch.load(weights_only=True)`` reads them)."""
        return self.model_dump()

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str | None = None):
        """Validated config from a mapping; ConfigError naming each bad key (prefixed with ``where``)."""
        if not isinstance(d, dict):
            raise ConfigError(
                f"{where or cls.__name__}: expected a mapping of config keys, got {type(d).__name__}"
            )
        try:
            return cls.model_validate(d)
        except ValidationError as exc:
            msg = format_validation_error(exc)
            raise ConfigError(f"{where}: {msg}" if where else msg) from None
