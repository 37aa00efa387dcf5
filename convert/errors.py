"""Domain errors: each carries one clear, user-facing line and the exit code the CLI returns.

The one table of error types and exit codes: bad arguments exit 2, everything else the user can
fix (unreadable input, a colour table with a bad line, an output that cannot be written) exits 1.
"""


class LabelVolumesError(Exception):
    """Base class of every error the user can fix (bad input, bad arguments, existing output)."""

    exit_code = 1


class ArgumentError(LabelVolumesError):
    """A command-line argument, scene-file key or operator option is invalid (exit code 2)."""

    exit_code = 2


class InputError(LabelVolumesError):
    """The label field cannot be read or is not a usable label field."""


class ColorTableError(LabelVolumesError):
    """The colour table cannot be read; messages name the file and line."""


class OutputError(LabelVolumesError):
    """The output folder cannot be written (exists and is not empty, not creatable, ...)."""


class RenderError(LabelVolumesError, RuntimeError):
    """A render could not be written (no camera, an unwritable folder, Blender failed)."""


class FarmError(LabelVolumesError):
    """A worker process or a Dask task failed for good: the worker's own error and exit code
    (2 for a bad argument found while rendering, 1 otherwise)."""

    def __init__(self, message: str, exit_code: int = 1, reported: bool = False) -> None:
        super().__init__(message)
        self.exit_code = exit_code
        self.reported = reported  # the worker said why (a bad input: trying again won't help)

    def __reduce__(self) -> tuple:  # Dask sends it back pickled: keep the code
        return (type(self), (str(self), self.exit_code, self.reported))
