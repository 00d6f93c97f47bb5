"""The one user-facing error type: a sentence naming the file and the problem."""


class PixelrayError(Exception):
    """Bad input or an unusable store. The CLI prints the message and exits with `exit_code`."""

    exit_code = 2
