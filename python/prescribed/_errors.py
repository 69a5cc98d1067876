"""The exceptions of ``prescribed`` (defined in Python so that they pickle with their attributes,
e.g. across Dask workers)."""

from typing import Optional


class Error(Exception):
    """An error of ``prescribed`` that is not about a scenario's content: an I/O error, a folder in
    use, a bad argument (a wrong shape to :func:`prescribed.care`), a failed simulation."""


class ScenarioError(Error):
    """A scenario (file, TOML text or ``set`` override) that cannot be run: a syntax error, an
    unknown or missing key, a value of the wrong type, a value a constructor rejects.

    Attributes:
        key: the dotted key the error is about (``"controller.law.k_c"``; array elements
            1-based), or ``None`` for syntax and I/O errors.
        line: the 1-based line of the key in the scenario text, or ``None`` (a value given by
            ``set``, or no line known).
    """

    def __init__(self, message: str, key: Optional[str] = None, line: Optional[int] = None):
        super().__init__(message)
        self.key = key
        self.line = line

    def __reduce__(self):
        return (type(self), (str(self), self.key, self.line))
