"""Project exceptions: user errors (exit 2) and internal failures (exit 1)."""
from __future__ import annotations


class TdemError(Exception):
    """Bad user input. Rendered as one line naming file, key and value; exit status 2."""

    def __init__(self, file: str, key: str, message: str, value: object = None, has_value: bool = True):
        self.file, self.key, self.message, self.value = str(file), key, message, value
        line = f"{one_line(self.file)}: {one_line(key)}: {message}" if key else \
            f"{one_line(self.file)}: {message}"
        if has_value:
            line += f", got {value!r}" if not isinstance(value, (int, float)) else f", got {value}"
        super().__init__(one_line(line))


def one_line(text: str) -> str:
    """Escape line breaks so that a message stays on one line."""
    return str(text).replace("\r", "\\r").replace("\n", "\\n")


class NumericalError(RuntimeError):
    """An internal numerical failure (a NaN, a singular factor): exit status 1, with an explanation."""
