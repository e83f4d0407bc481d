"""Exceptions raised by fibertab.

Every error the library raises on bad input derives from :class:`FibertabError`, so a caller
(the command line in particular) can turn all of them into one clean message.
"""

from __future__ import annotations


class FibertabError(Exception):
    """Base class of all fibertab errors. The message says what was wrong and what is allowed."""


class ParameterError(FibertabError, ValueError):
    """A model or table parameter is unknown or out of its range."""


class UnknownModelError(ParameterError, KeyError):
    """A model name that is not in the registry."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class DeviceError(FibertabError, RuntimeError):
    """No usable OpenCL platform or device, or a device selection that matches none."""


class KernelError(FibertabError, RuntimeError):
    """An OpenCL kernel failed to build or to run."""


class TableFileError(FibertabError, OSError):
    """A table file that cannot be written or read."""


class ForeignFileError(TableFileError):
    """A readable EXR file that is not a fibertab table (no fibertab schema)."""


class CorruptFileError(TableFileError):
    """A fibertab table whose header or pixels are damaged or inconsistent."""


class FormatVersionError(TableFileError):
    """A fibertab table written in a format version this library does not know."""


class PlanError(ParameterError):
    """A sweep plan that cannot be read: bad TOML, an unknown key, a value list that is empty."""


class SweepError(FibertabError, RuntimeError):
    """A sweep that cannot run: no scheduler at the address, no workers, an output folder in use."""
