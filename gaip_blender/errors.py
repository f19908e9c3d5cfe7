"""The project's documented error types. Parsers and decoders raise only these (with a message)."""


class GaipError(Exception):
    """Base class for every error the product reports to a user."""


class InputError(GaipError, ValueError):
    """A user file or stream is malformed. The message names the file and the line, frame or field."""

    def __init__(self, message, path=None, line=None, frame=None, field=None):
        where = []
        if path is not None:
            where.append(str(path))
        if line is not None:
            where.append(f"line {line}")
        if frame is not None:
            where.append(f"frame {frame}")
        if field is not None:
            where.append(f"field {field!r}")
        self.path, self.line, self.frame, self.field = path, line, frame, field
        super().__init__(f"{': '.join([', '.join(where), message]) if where else message}")


class ModelError(GaipError):
    """The model file is missing, corrupt or does not match its card."""


class DeviceError(GaipError):
    """A serial device or protocol problem."""
