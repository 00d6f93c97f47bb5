"""The user-facing error types: a sentence naming the file and the problem.

`PixelrayError` is what the CLI prints (and exits with `exit_code`). The core's errors arrive
as one subclass per kind of core error (raised by the bindings, `pixelray_core::Error`); they
are `ValueError`s too, as bad arguments.
"""


class PixelrayError(Exception):
    """Bad input or an unusable store. The CLI prints the message and exits with `exit_code`."""

    exit_code = 2


class CoreError(PixelrayError, ValueError):
    """An error the Rust core reports (its sentence)."""


class InvalidVolumeError(CoreError):
    """The volume (its size, spacing or values) is unusable."""


class InvalidCameraError(CoreError):
    """No view sample camera for that direction, up vector or image size."""


class InvalidParameterError(CoreError):
    """A parameter is out of range or unknown."""


class InvalidTransferFunctionError(CoreError):
    """The transfer function is malformed."""


class InvalidPriError(CoreError):
    """A PRI's arrays disagree (counts, knots, image or tile sizes)."""


def one_line(e: BaseException) -> str:
    """A library exception's message on one line, without a trailing full stop (its type's
    name when it has none), to end a sentence of ours."""
    return " ".join(str(e).split()).rstrip(".") or type(e).__name__
