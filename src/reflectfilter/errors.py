"""The one error family of reflectfilter.

The library raises these and never prints or exits; the CLI catches
:class:`ReflectFilterError` once and turns it into one line on stderr and exit code 2.
"""

from __future__ import annotations


class ReflectFilterError(Exception):
    """Base of every error the library raises on purpose."""


class ScanFormatError(ReflectFilterError):
    """A scan file is broken, truncated, or lacks a required field."""


class ScanDataError(ReflectFilterError):
    """Scan arrays are inconsistent (lengths, shapes, values)."""


class ConfigError(ReflectFilterError):
    """A configuration value is missing, of the wrong type or out of range."""


class SceneError(ReflectFilterError):
    """A simulation scene description is invalid."""


class OutputError(ReflectFilterError):
    """An output file could not be written."""


class MissingExtraError(ReflectFilterError):
    """An optional dependency is not installed; the message names the pip extra."""

    def __init__(self, module: str, extra: str) -> None:
        super().__init__(
            f"optional dependency '{module}' is not installed: pip install 'reflectfilter[{extra}]'"
        )
