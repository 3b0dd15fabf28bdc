"""Domain errors. Every message is meant for the user: it says what is wrong
with the input and how to fix it. The CLI prints ``str(err)`` on one line; the
service maps these to 4xx JSON."""

from __future__ import annotations


class KneetrackError(Exception):
    """Base class of every error kneetrack raises on purpose."""


class InputError(KneetrackError, ValueError):
    """The data given to kneetrack is unusable (shape, units, time, values).

    ``source`` names the file or stream the data came from, when known.
    """

    def __init__(self, message: str, *, source: str | None = None):
        self.source = source
        self.message = message
        super().__init__(f"{source}: {message}" if source else message)


class FormatError(InputError):
    """A file could not be read as the format it claims (or was detected) to be."""


class SensorChoiceError(FormatError):
    """A file holds several sensors and nothing says which is on the thigh and which on the shank.

    ``sensor_labels`` are the sensors it holds (the labels to choose from); ``file_format`` the
    format it was read as."""

    def __init__(self, message: str, *, sensor_labels: list[str], file_format: str, source: str | None = None):
        self.sensor_labels = list(sensor_labels)
        self.file_format = file_format
        super().__init__(message, source=source)


class CalibrationError(KneetrackError):
    """A calibration motion (still standing, AA-rotation) is unusable."""

    def __init__(self, message: str, *, quality: dict | None = None):
        self.quality = quality or {}
        super().__init__(message)
