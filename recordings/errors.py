"""The one error type of the recordings package."""


class RecordingError(Exception):
    """A recording could not be written, read or repaired; the message says what to do."""
