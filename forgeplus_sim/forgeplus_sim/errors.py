"""The root of every forgeplus error, and forgeplus_sim's own: plain messages that name the
valid choices. Each package has one subclass of :class:`ForgeplusError` (``SimError`` here,
``ControlError``, ``LlmError``, ``EvalError``, ``TrainError``), and a caller that wants any of
them catches the root."""
from __future__ import annotations

__all__ = ["ForgeplusError", "SimError", "ConfigError", "UnknownNameError", "StagingError"]


class ForgeplusError(Exception):
    """Root of every error raised by a forgeplus package."""


class SimError(ForgeplusError):
    """Root of every error raised by forgeplus_sim."""


class ConfigError(SimError, ValueError):
    """A world configuration that cannot be built or disagrees with the model."""


class UnknownNameError(ConfigError, KeyError):
    """An unknown task, gripper, object class or flow; the message lists the valid names."""

    def __init__(self, kind: str, name: object, valid: tuple[str, ...] | list[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = tuple(valid)
        super().__init__(f"unknown {kind} {name!r}; valid choices: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would repr() the message otherwise
        return str(self.args[0])


class StagingError(SimError, RuntimeError):
    """A scripted staging step could not reach its goal (the world is left as it is)."""
