"""Exceptions that carry a user-facing, one-line message."""


class NanoposError(ValueError):
    """Bad input or an impossible request.

    The message must say what is wrong and what is allowed; the CLI prints it as one
    line (``nanopos: error: <message>``) instead of a traceback.
    """


class ActuatorLimitError(NanoposError):
    """A simulated (or real) run exceeded an actuator limit (DAC, supply, current, power,
    stroke): the run happened but its result must not be used.  An ILC run stops on it and keeps
    the iterations completed before it."""


def require(condition: bool, message: str) -> None:
    """Raise :class:`NanoposError` with ``message`` unless ``condition`` holds.

    Parameters
    ----------
    condition : bool
        The condition that must hold.
    message : str
        The one-line error message: what is wrong and what is allowed.

    Raises
    ------
    NanoposError
        If ``condition`` is false.
    """
    if not condition:
        raise NanoposError(message)
