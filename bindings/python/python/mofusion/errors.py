"""The exceptions mofusion raises. Each carries the runtime's message, which names the problem.

Every one is a :class:`MofusionError`; those about a bad argument are also a :class:`ValueError`
and an unknown prompt also a :class:`LookupError`.
"""


class MofusionError(Exception):
    """Base of every mofusion exception."""


class ModelError(MofusionError):
    """A model or text-encoder file that cannot be read or is not a valid model."""


class PromptError(MofusionError, LookupError):
    """A prompt the model file's prompt bank does not hold; the message lists those it does."""


class RequestError(MofusionError, ValueError):
    """A request the generator refuses: length, sampler (steps, eta), guidance, condition, known parts."""


class InputError(MofusionError, ValueError):
    """An input that cannot be read or does not fit: music, a motion, a robot description or mapping."""


class OutputError(MofusionError):
    """An output file that cannot be written (nothing, not even a partial file, is left behind)."""


class RobotError(MofusionError, ValueError):
    """Retargeting refused the motion, the robot or the mapping."""
