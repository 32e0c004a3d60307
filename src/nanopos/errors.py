"""Exceptions that carry a user-facing, one-line message."""


class NanoposError(ValueError):
    """Bad input or an impossible request.

    The message must say what is wrong and what is allowed; the CLI prints it as one
    line (``nanopos: error: <message>``) instead of a traceback.
    """


def require(condition: bool, message: str) -> None:
    """Raise :class:`NanoposError` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise NanoposError(message)
