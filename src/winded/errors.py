"""One root error type.  Expected, user-caused problems raise a subclass of
`WindedError`; the CLI turns them into one line on stderr and exit code 2.
Messages name the file/line/field and state what was expected.

Input that is accepted but probably wrong (a header frame time the motion contradicts, a
skeleton no human has) is warned about with `warn`: a `WindedWarning` through Python's
`warnings` (the CLI prints each as one `winded: warning: ...` line on stderr) and the same
line appended to an `info` dict's "warnings" list, which the session carries into the CSV and
JSON metadata."""
import warnings


class WindedError(Exception):
    """Root of every expected winded error."""


class InputError(WindedError):
    """A malformed input file or stream.  Message: 'FILE:LINE: what was wrong; expected ...'."""


class ParameterError(WindedError, ValueError):
    """An absurd or out-of-range parameter.  Message names the parameter and its valid range."""


class WindedWarning(UserWarning):
    """Accepted input that is probably wrong.  Message: 'FILE: what was measured; the fix'."""


def warn(message: str, info: dict | None = None) -> None:
    """Warn once (one line) and record `message` in info["warnings"] when info is given."""
    if info is not None:
        info.setdefault("warnings", []).append(message)
    warnings.warn(WindedWarning(message), stacklevel=2)


def check_range(name: str, value, low, high, *, unit: str = "") -> float:
    """Return float(value) if low <= value <= high, else raise ParameterError naming the field."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not (low <= v <= high):  # also rejects NaN
        u = f" {unit}" if unit else ""
        raise ParameterError(f"{name} must be between {low} and {high}{u}, got {value!r}")
    return v
