"""One result of validating a stage (usd/validate.py, usd/validate_record.py)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Finding"]


@dataclass(frozen=True, order=True)
class Finding:
    """One validation result.

    Attributes
    ----------
    severity : str
        ``"error"``, ``"warning"`` or ``"info"``.
    check : str
        The validator's identifier (``usdSkelValidators:…``) or ours (``usdanim:…``).
    message : str
    sites : tuple of str
        Prim or property paths (or layer identifiers) the finding is about.
    """

    severity: str
    check: str
    message: str
    sites: tuple[str, ...] = ()

    def format(self) -> str:
        where = f" [{', '.join(self.sites)}]" if self.sites else ""
        return f"{self.severity}: {self.check}: {self.message}{where}"
