"""Preview: the predicted effect of a pending action, from running it on a copy of the lab.

This is the console's privilege, not the agent's: ``labconsole`` may touch ``sim``, the agent
may not. The copy runs the action in full (the pour's closed loop, the electrode settling), and
the preview reports only what a person could read off the instruments and the robot
(balance, pH/EC readings, what is held, the fault), never the simulator's ground truth.
"""

from __future__ import annotations

import copyreg
import time
import types
from typing import TYPE_CHECKING, Any

from labconsole.runtime.protocol import Prediction

if TYPE_CHECKING:
    from sim import Lab

__all__ = ["Prediction", "clone_lab", "predict"]

# ``Lab.clone()`` deep-copies the dispensers, whose reagent records hold read-only
# ``mappingproxy`` tables that ``copy.deepcopy`` cannot copy. Teaching copy (through the
# public copyreg table) to copy a proxy as a proxy over a copied dict makes the clone work and
# changes nothing else. Remove once sim's records copy themselves.
copyreg.pickle(types.MappingProxyType, lambda proxy: (types.MappingProxyType, (dict(proxy),)))


def _readings(lab: Lab, holding: Any) -> dict[str, Any]:
    r = lab.read_sensors()
    return {"balance_g": r.balance_g, "ph": r.ph, "ec_us_cm": r.ec_us_cm, "holding": holding}


def clone_lab(lab: Lab) -> Any:
    """An independent copy of ``lab`` (``sim.Lab.clone``)."""
    return lab.clone()


def predict(copy: Any, action: dict[str, Any], holding: Any = None) -> Prediction:
    """Run ``action`` on ``copy`` (a clone: it is changed) and report the readings around it.

    Args:
        copy: A clone of the lab, from :func:`clone_lab`.
        action: The pending action, ``{"action": ..., "args": {...}}``.
        holding: What the agent's state says the gripper holds now (the "before").
    """
    t0 = time.perf_counter()
    try:
        before = _readings(copy, holding)
        result = copy.execute(action)
        fb = {k: v for k, v in dict(result.feedback).items() if k not in ("tool_pose", "joint_pos")}
        after = _readings(copy, fb.get("holding", holding))
        return Prediction(action, result.ok, result.fault, result.message, float(result.lab_time_s), before, after, fb, time.perf_counter() - t0)
    except Exception as exc:  # a preview must never take the console down
        return Prediction(action, False, None, "", 0.0, {}, {}, {}, time.perf_counter() - t0, error=f"{type(exc).__name__}: {exc}")
    finally:
        close = getattr(copy, "close", None)
        if close is not None:
            try:
                close()
            except Exception:
                pass
