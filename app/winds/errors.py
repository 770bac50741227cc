"""The importers' one error type: it names the file, where in it, what was found and what was expected."""

from __future__ import annotations


class WindImportError(ValueError):
    """A wind or atmosphere file that cannot be imported; nothing of it is used.

    Attributes
    ----------
    source : the file's name (or ``"upload"``).
    where : where in the file: ``"line 14"``, ``"line 14, column SKNT"``, ``"variable u"``, ``"header"``...
    message : what is wrong and what was expected.
    """

    def __init__(self, source: str, where: str, message: str) -> None:
        super().__init__(f"{source}: {where}: {message}" if where else f"{source}: {message}")
        self.source = source
        self.where = where
        self.message = message

    def to_dict(self) -> dict[str, str]:
        """The error as the API and the CLI report it."""
        return {"file": self.source, "where": self.where, "message": self.message}
