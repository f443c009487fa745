"""Export a recording to a Rerun ``.rrd`` file (rerun-sdk 0.41).

Entity layout (the blueprint below arranges it):

- ``camera`` (Pinhole, from the frame's intrinsics), ``camera/rgb`` (EncodedImage, the JPEG as
  recorded, no re-encode), ``camera/depth`` (DepthImage, mm, ``meter=1000``);
- ``sensors/balance_g``, ``sensors/ph``, ``sensors/ec_us_cm`` (Scalars; a null reading is skipped);
- ``events`` (TextLog: one line per non-sensor, non-camera event; gate blocks and vetoes WARN);
- ``world/arm/tool`` and ``world/labware/<id>`` (Transform3D + a small box) when ``state`` events
  carry poses ``[x, y, z, qw, qx, qy, qz]`` (``data["A"]["tool_pose"]``,
  ``data["E"][id]["pose"]``); recordings without poses simply have an empty 3-D view.

Timelines: ``lab_time`` (duration, s since reset), ``wall_time`` (timestamp), ``seq`` and
``step`` (sequences). Reads through :func:`recordings.read_events`, so a truncated recording
exports everything it holds.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .errors import RecordingError
from .reader import frame_of, read_events
from .info import recording_info

SENSOR_FIELDS = ("balance_g", "ph", "ec_us_cm")
_LABWARE_HALF_SIZE = 0.03   # m; poses carry no extents, a 6 cm box is a readable marker


def export_rerun(mcap_path: str | os.PathLike[str], rrd_path: str | os.PathLike[str]) -> None:
    """Write every event of ``mcap_path`` to a Rerun recording ``rrd_path`` with a blueprint."""
    import rerun as rr  # lazy: rerun-sdk is large and only exports need it

    info = recording_info(mcap_path)
    if info["events"] == 0:
        raise RecordingError(f"{mcap_path} holds no events; nothing to export")
    trial_id = info["trial_id"] or Path(mcap_path).stem
    rec = rr.RecordingStream("labevolver", recording_id=str(trial_id))
    rec.save(str(rrd_path), default_blueprint=_blueprint())
    rec.send_recording_name(str(trial_id))
    for field in SENSOR_FIELDS:
        rec.log(f"sensors/{field}", rr.SeriesLines(names=field), static=True)
    for event in read_events(mcap_path):
        try:
            _log_event(rr, rec, event)
        except (TypeError, ValueError, KeyError, AttributeError, OverflowError) as exc:
            # read_events checked the envelope; a payload field of an unexpected shape ends here.
            raise RecordingError(f"{mcap_path}: {event.get('type')} event seq {event.get('seq')} cannot be exported "
                                 f"({type(exc).__name__}: {exc})") from None
    rec.flush()
    rec.disconnect()


def _blueprint() -> Any:
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="camera", contents="$origin/rgb", name="RGB"),
                rrb.Spatial2DView(origin="camera", contents="$origin/depth", name="Depth"),
            ),
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="Arm and labware"),
                rrb.TimeSeriesView(origin="sensors", name="Sensors"),
                rrb.TextLogView(origin="events", name="Events"),
            ),
        ),
        collapse_panels=True,
    )


def _log_event(rr: Any, rec: Any, event: dict[str, Any]) -> None:
    rec.set_time("seq", sequence=int(event["seq"]))
    rec.set_time("step", sequence=int(event.get("step", 0)))
    rec.set_time("lab_time", duration=float(event["t_lab"]))
    rec.set_time("wall_time", timestamp=float(event["t_wall"]))
    kind = event["type"]
    data = event.get("data", {})
    if kind == "sensor":
        for field in SENSOR_FIELDS:
            value = data.get(field)
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                rec.log(f"sensors/{field}", rr.Scalars(float(value)))
    elif kind == "camera":
        frame = frame_of(event)
        fx, fy, cx, cy = frame.intrinsics
        if fx > 0 and fy > 0:
            rec.log("camera", rr.Pinhole(focal_length=[fx, fy], principal_point=[cx, cy],
                                         width=frame.width, height=frame.height))
        if frame.rgb_jpeg is not None:
            rec.log("camera/rgb", rr.EncodedImage(contents=frame.rgb_jpeg, media_type="image/jpeg"))
        if frame.depth_u16 is not None:
            rec.log("camera/depth", rr.DepthImage(frame.depth_mm(), meter=1000.0))
    else:
        if kind == "state":
            _log_poses(rr, rec, data)
        text, level = _describe(event)
        rec.log("events", rr.TextLog(text, level=level))


def _log_poses(rr: Any, rec: Any, state: dict[str, Any]) -> None:
    tool = (state.get("A") or {}).get("tool_pose")
    if _is_pose(tool):
        _log_pose(rr, rec, "world/arm/tool", tool, "tool")
    for obj, attrs in (state.get("E") or {}).items():
        pose = attrs.get("pose") if isinstance(attrs, dict) else None
        if _is_pose(pose):
            _log_pose(rr, rec, f"world/labware/{obj}", pose, str(obj))


def _is_pose(value: Any) -> bool:
    return (isinstance(value, (list, tuple)) and len(value) == 7
            and all(isinstance(v, (int, float)) for v in value))


def _log_pose(rr: Any, rec: Any, entity: str, pose: list[float], label: str) -> None:
    x, y, z, qw, qx, qy, qz = (float(v) for v in pose)
    rec.log(entity, rr.Transform3D(translation=[x, y, z],
                                   quaternion=rr.Quaternion(xyzw=[qx, qy, qz, qw])))
    rec.log(entity, rr.Boxes3D(half_sizes=[[_LABWARE_HALF_SIZE] * 3], labels=[label]))


def _describe(event: dict[str, Any]) -> tuple[str, str]:
    """One readable line and a TextLog level for an event."""
    kind, data = event["type"], event.get("data", {})
    level = "INFO"
    if kind == "log":
        level = {"debug": "DEBUG", "warning": "WARN", "error": "ERROR"}.get(
            str(data.get("level", "")).lower(), "INFO")
        return f"[{data.get('name', '')}] {data.get('message', '')}", level
    if kind == "gate" and str(data.get("verdict", "")).lower() not in ("", "pass", "allow", "ok"):
        level = "WARN"
    if kind == "decision" and str(data.get("decision", "")).lower() == "veto":
        level = "WARN"
    if kind == "dispatch" and str(data.get("result", "ok")).lower() != "ok":
        level = "ERROR"
    summary = json.dumps(data, separators=(",", ":"), default=str)
    if len(summary) > 300:
        summary = summary[:297] + "..."
    return f"{kind} (step {event.get('step', 0)}): {summary}", level
