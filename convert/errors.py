"""Domain errors: each carries one clear, user-facing line."""


class LabelVolumesError(Exception):
    """Base class of every error the user can fix (bad input, bad arguments, existing output)."""


class InputError(LabelVolumesError):
    """The label field cannot be read or is not a usable label field."""


class ColorTableError(LabelVolumesError):
    """The colour table cannot be read; messages name the file and line."""


class OutputError(LabelVolumesError):
    """The output folder cannot be written (exists and is not empty, not creatable, ...)."""
