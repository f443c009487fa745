"""MCAP recordings of trials: crash-safe writer, streaming reader, recovery, Rerun export.

Knows the event dict shape of docs/contracts.md and nothing else of ours. Rerun is imported only
inside :func:`recordings.rerun_export.export_rerun` (it is large).
"""

from .errors import RecordingError
from .info import recording_info
from .reader import Frame, Recording, events_for_steps, read_events
from .recover import RecoveryReport, recover
from .writer import RecordingWriter


def export_rerun(mcap_path, rrd_path) -> None:  # noqa: ANN001 - see rerun_export.export_rerun
    """Export a recording to a Rerun ``.rrd`` file (see :mod:`recordings.rerun_export`)."""
    from .rerun_export import export_rerun as _export

    _export(mcap_path, rrd_path)


__all__ = [
    "Frame", "Recording", "RecordingError", "RecordingWriter", "RecoveryReport",
    "events_for_steps", "export_rerun", "read_events", "recording_info", "recover",
]
