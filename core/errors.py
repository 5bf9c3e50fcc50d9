"""The project's own exceptions: every user-facing failure is one of these, never a numpy traceback."""

from __future__ import annotations

from dataclasses import dataclass, field


class ProcAgeError(Exception):
    """Base class of every error ProcAge reports to a user."""


VALUE_CHARS = 80
"""At most this many characters of a value are shown in a message (a table of 10⁶ items stays one line)."""


def brief(value: object, limit: int = VALUE_CHARS) -> str:
    """``repr(value)``, cut to ``limit`` characters with an ellipsis and the full length when longer."""
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[:limit - 1]}… ({len(text)} characters)"


@dataclass
class Problem:
    """One thing wrong with an input: where it is, what was found and what was expected."""

    where: str  # file or object name
    key: str  # dotted key inside it, e.g. "nodes[3].sizes"
    value: object
    expected: str

    def __str__(self) -> str:
        loc = f"{self.where}: " if self.where else ""
        key = f"{self.key}" if self.key else "(document)"
        return f"{loc}{key} = {brief(self.value)}: expected {self.expected}"


@dataclass
class ProblemList(ProcAgeError):
    """Several problems found at once (a preset is checked whole before anything fails)."""

    problems: list[Problem] = field(default_factory=list)

    def __post_init__(self) -> None:
        super().__init__(str(self))

    def __str__(self) -> str:
        n = len(self.problems)
        head = f"{n} problem{'s' if n != 1 else ''}"
        return head + ":\n" + "\n".join(f"  - {p}" for p in self.problems)


class ParameterError(ProcAgeError):
    """A node parameter is out of its bounds or of the wrong kind."""


class GeometryError(ProcAgeError):
    """Geometry cannot be processed as asked (no room left for a relative size, empty selection …)."""


class BudgetError(ProcAgeError):
    """A requested resolution would exceed the configured point or memory budget."""


class NonFiniteError(ProcAgeError):
    """A step produced NaN or infinite values (parameters far outside what the physics can take)."""


class CacheError(ProcAgeError):
    """A cache folder or file cannot be used."""


class FrameError(Exception):
    """Frame ``frame`` failed with ``cause``; a user error when the cause is a :class:`ProcAgeError`."""

    def __init__(self, frame: int, cause: BaseException) -> None:
        self.frame = int(frame)
        self.cause = cause
        kind = "" if isinstance(cause, ProcAgeError) else f"{type(cause).__name__}: "
        super().__init__(f"frame {self.frame} failed: {kind}{cause}")

    @property
    def user_error(self) -> bool:
        """True when the cause is the input's fault (exit code 2), False for an internal error (1)."""
        return isinstance(self.cause, ProcAgeError)
