"""Exceptions that carry a user-facing, one-line message."""


class NanoposError(ValueError):
    """Bad input or an impossible request.

    The message must say what is wrong and what is allowed; the CLI prints it as one
    line (``nanopos: error: <message>``) instead of a traceback.
    """


class ActuatorLimitError(NanoposError):
    """A simulated (or real) run exceeded an actuator limit (DAC, supply, current, power,
    stroke): the run happened but its result must not be used.  An ILC run stops on it and keeps
    the iterations completed before it.

    The message is ``<what was exceeded> (<hint>)``; the twin's hint (:attr:`PYTHON_HINT`)
    names its Python argument ``on_limit``.  A front end that has no such argument replaces
    it with :meth:`with_hint` (the command line names its own options).
    """

    #: What the library suggests to a Python caller of the twin.
    PYTHON_HINT = "reduce the amplitude, or pass on_limit='warn' to simulate anyway"

    @property
    def problem(self) -> str:
        """The message without the trailing ``(PYTHON_HINT)``: only what was exceeded."""
        msg = str(self)
        tail = f" ({self.PYTHON_HINT})"
        return msg[: -len(tail)] if msg.endswith(tail) else msg

    def with_hint(self, hint: str) -> "ActuatorLimitError":
        """The same error with ``hint`` in place of the Python hint.

        Parameters
        ----------
        hint : str
            What the user can do where the error is shown (empty: no hint).

        Returns
        -------
        ActuatorLimitError
            A new error, message ``<problem> (<hint>)``, chained to this one.
        """
        new = ActuatorLimitError(f"{self.problem} ({hint})" if hint else self.problem)
        new.__cause__ = self
        return new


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
