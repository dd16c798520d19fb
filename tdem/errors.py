"""Project exceptions: user errors (exit 2) and internal failures (exit 1)."""
from __future__ import annotations

MAX_VALUE_CHARS = 200        # a value longer than this is cut in an error line
MAX_LINE_CHARS = 1000        # an error line never exceeds this


class TdemError(Exception):
    """Bad user input. Rendered as one line naming file, key and value; exit status 2."""

    def __init__(self, file: str, key: str, message: str, value: object = None, has_value: bool = True):
        self.file, self.key, self.message, self.value = str(file), key, message, value
        file = clip(self.file, 2 * MAX_VALUE_CHARS)
        line = f"{file}: {clip(key)}: {message}" if key else f"{file}: {message}"
        if has_value:
            line += f", got {clip(value if isinstance(value, (int, float)) else _repr(value))}"
        super().__init__(one_line(line))


def _repr(value: object) -> str:
    """repr, or a depth-limited one (reprlib) for values nested too deep for repr."""
    try:
        return repr(value)
    except RecursionError:
        import reprlib
        short = reprlib.Repr()
        short.maxlevel = 4
        return short.repr(value)


def one_line(text: str, limit: int = MAX_LINE_CHARS) -> str:
    """The text on one printable line of at most ``limit`` characters: line breaks, escape
    sequences and every other non-printable character are written as Python escapes."""
    text = str(text)
    if len(text) > 4 * limit:
        text = text[: 4 * limit]
    out = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return out if len(out) <= limit else out[: limit - 3] + "..."


def clip(text: object, limit: int = MAX_VALUE_CHARS) -> str:
    """``text`` escaped like one_line and cut to ``limit`` characters, the length noted."""
    text = str(text)
    short = one_line(text, limit=10 * limit)
    if len(short) <= limit:
        return short
    return f"{short[:limit]}... ({len(text)} characters)"


class NumericalError(RuntimeError):
    """An internal numerical failure (a NaN, a singular factor): exit status 1, with an explanation."""
