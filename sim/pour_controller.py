"""The pour controller: PD on wrist tilt velocity, closed on the balance reading.

The arm holds the source so that it turns about its own lip, which stays ``POUR_CLEARANCE_M``
above the target's opening (a joint-space tilt table from IK, one entry per 0.05 rad). Each
control tick reads the balance, updates the tilt command, sends the joint set-points, and feeds
the source's *measured* pose from MuJoCo to the outflow model (``sim.pouring``): the stream lands
in the target, or spills when its landing point misses the opening.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from sim import scene as sc
from sim.motion import SAFE_Z, ActionError, Motion
from sim.pouring import DRIP_MIN_TILT_RAD, PourModel, critical_tilt_rad
from sim.robot import JOINT_SPEED_RAD_S, SPEED_MARGIN, Unreachable, tilt_rotation, tool_rotation

TILT_SPEED_RAD_S = 1.2
# Lip above the target's rim while pouring, m: high enough that the hand, which swings below the
# grasp point past 90 degrees of tilt, clears the balance.
POUR_CLEARANCE_M = 0.05
POUR_DRAIN_S = 1.5  # hold just below the flow threshold after a pour so the lip film drips in, s
POUR_TIMEOUT_S = 60.0
TILT_STEP_RAD = 0.05
POUR_YAW = -math.pi  # fingers close along world y, so the hand's wide side lies along y
MAX_TILT_RAD = 2.0  # 115 deg: empties any of our vessels; beyond it the hand dips too low
#: Horizontal throw of the stream as a share of sqrt(2 g h) x fall time (part of the stream
#: clings to the outer wall and leaves with less than the weir velocity).
THROW_FACTOR = 0.5
DRY_FLOW_G_S = 0.02
LIP_DRIES_S = 300.0  # a wetted glass lip stays wet this long, s
TAP_MIN_G = 0.005  # below this a tap is not worth it, g
TAP_ACCEL_G = 4.0
TAP_AMPLITUDE_RAD = 0.08
TAP_HZ = 5.0
TAP_S = 0.6
RATE_FILTER_S = 0.15  # time constant of the balance-rate estimate behind the D term, s
#: How late the balance shows a change of flow, s: the stream's fall (~0.1 s), the balance's
#: filter and display (~0.1 s) and the rate filter above. What adaptive PD designs against.
FLOW_LATENCY_S = 0.3
#: Adaptive PD's design: the flow loop (tilt -> flow, closed by the D term) crosses over at
#: 1 / (2 x latency) (about 60 degrees of phase margin against a pure delay), and the mass loop
#: is four times slower than the flow loop (the usual separation of a cascade).
ADAPT_FLOW_BANDWIDTH_S = 1.0 / (2.0 * FLOW_LATENCY_S)
ADAPT_SEPARATION = 4.0
ADAPT_MIN_FLOW_G_S = 0.5  # flow the balance must show before a sample enters the fit, g/s
ADAPT_MIN_SAMPLES = 10
DRIP_WINDOW_START_S = 0.5  # what arrives after this much of the drain hold is the lip's drip, s


class FlowGainEstimator:
    """Online least squares of the flow the balance shows against the tilt ``FLOW_LATENCY_S``
    earlier, ``q = b (theta - theta_0)``, with forgetting: the liquid's flow gain b (g/s per rad)
    near the tilt being poured at. Adaptive PD's only model; it starts empty every pour.
    """

    def __init__(self, forgetting: float = 0.98) -> None:
        self.lam = forgetting
        self.p = np.eye(2) * 1e4
        self.w = np.zeros(2)
        self.samples = 0

    def add(self, tilt_rad: float, flow_g_s: float) -> None:
        x = np.array([tilt_rad, 1.0])
        px = self.p @ x
        k = px / (self.lam + x @ px)
        self.w = self.w + k * (flow_g_s - x @ self.w)
        self.p = (self.p - np.outer(k, px)) / self.lam
        self.samples += 1

    @property
    def gain_g_s_rad(self) -> float | None:
        """The fitted flow gain, g/s per rad; None until the fit has enough samples."""
        if self.samples < ADAPT_MIN_SAMPLES or self.w[0] <= 1.0:
            return None
        return float(self.w[0])

    def gains(self) -> tuple[float, float] | None:
        """(kp, kd) that place the flow loop at ``ADAPT_FLOW_BANDWIDTH_S`` and the mass loop
        ``ADAPT_SEPARATION`` times slower, for the fitted flow gain; None without a fit."""
        b = self.gain_g_s_rad
        if b is None:
            return None
        kd = ADAPT_FLOW_BANDWIDTH_S / b
        return kd * ADAPT_FLOW_BANDWIDTH_S / ADAPT_SEPARATION, kd


def tilt_speed_limit(dq_dtheta: np.ndarray) -> float:
    """Fastest tilt rate (rad/s) that keeps every joint within its planning speed limit."""
    need = np.abs(dq_dtheta)
    with np.errstate(divide="ignore"):
        lim = np.where(need > 1e-9, JOINT_SPEED_RAD_S * SPEED_MARGIN / need, np.inf)
    return float(min(TILT_SPEED_RAD_S, lim.min()))


class PourController:
    """One pour; :meth:`run` returns the action's feedback or raises ``ActionError``."""

    def __init__(self, motion: Motion, held: str, target: str, mass_g: float, kp: float, kd: float, pre_stop_g: float, approach_tilt_rad: float = 0.0,
                 adapt: bool = False, drain_s: float = POUR_DRAIN_S) -> None:
        self.motion, self.lab = motion, motion.physics
        self.held, self.target = held, target
        self.mass_g, self.kp, self.kd, self.pre_stop_g = float(mass_g), float(kp), float(kd), float(pre_stop_g)
        self.approach_tilt_rad = max(0.0, float(approach_tilt_rad))
        #: Adaptive PD: start from (kp, kd), then re-place the poles on the flow gain fitted
        #: online from the balance (``FlowGainEstimator``).
        self.adapt = bool(adapt)
        self.drain_s = min(max(float(drain_s), 0.0), POUR_DRAIN_S)
        self.src = self.lab.vessels[held]
        self.dst = self.lab.vessels[target]

    # -- geometry ------------------------------------------------------------------------------

    def _source_axis(self) -> tuple[np.ndarray, np.ndarray]:
        """Top centre (m) and axis (unit, up) of the source, from MuJoCo."""
        axis = self.lab.body_axis(self.held)
        return self.lab.body_pos(self.held) + axis * self.src.cfg.height_m / 2, axis

    def _lip(self) -> tuple[np.ndarray, float, np.ndarray]:
        """Lowest rim point (m), tilt from upright (rad) and the stream's horizontal heading.

        The stream leaves along the way the opening faces (the axis), whichever rim point is
        lowest (past 90 degrees that is the far side of the rim).
        """
        top, axis = self._source_axis()
        tilt = math.acos(float(np.clip(axis[2], -1.0, 1.0)))
        down = np.array([0.0, 0.0, -1.0]) + axis * axis[2]  # -z projected onto the rim plane
        n = float(np.linalg.norm(down))
        lowest = down / n if n > 1e-9 else np.zeros(3)
        heading = np.array([axis[0], axis[1], 0.0])
        hn = float(np.linalg.norm(heading))
        return top + self.src.cfg.radius_m * lowest, tilt, heading / hn if hn > 1e-9 else np.zeros(3)

    def _target_geometry(self) -> tuple[np.ndarray, float, float]:
        """Target axis xy, rim height and liquid surface height, m."""
        c = self.lab.body_pos(self.target)
        cfg = self.dst.cfg
        bottom = c[2] - cfg.height_m / 2
        rho = self.lab.liquid_of(self.dst).density_g_ml
        level = self.dst.liquid_g / rho * 1e-6 / (math.pi * cfg.radius_m**2)
        return c[:2], bottom + cfg.height_m, bottom + min(level, cfg.height_m)

    def _tilt_table(self, pivot: np.ndarray, offset: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles that turn the source about its lip, every TILT_STEP_RAD up to the reach."""
        lab = self.lab
        thetas, qs = [], []
        q = lab.arm_q()
        for k in range(int(MAX_TILT_RAD / TILT_STEP_RAD) + 1):
            th = k * TILT_STEP_RAD
            try:
                q = lab.kin.solve(pivot - tilt_rotation(th) @ offset, tool_rotation(th, yaw), q)
            except Unreachable:
                break
            if qs and np.max(np.abs(q - qs[-1])) > 0.6:
                break  # IK jumped to another branch: the arm cannot tilt further continuously
            thetas.append(th)
            qs.append(q.copy())
        return np.array(thetas), np.array(qs)

    # -- the skill ------------------------------------------------------------------------------

    def run(self) -> dict[str, Any]:
        lab, motion = self.lab, self.motion
        if self.src.liquid_g <= 1e-6:
            raise ActionError("pour.empty", f"{self.held} is empty")
        centre, rim_z, _ = self._target_geometry()
        r_t = self.dst.cfg.radius_m
        # Where the lip should be: over the opening, a little on the far side from where the
        # stream is thrown (the source leans toward -x), so the throw still lands inside.
        pivot = np.array([centre[0] + 0.4 * r_t, centre[1], rim_z + POUR_CLEARANCE_M])
        top, _ = self._source_axis()
        tcp = lab.tcp_pos()
        offset = (top - tcp) + np.array([-self.src.cfg.radius_m, 0.0, 0.0])
        start_tcp = pivot - offset
        # The hand is 0.2 m wide across the fingers: turn that side across the tilt plane, or
        # tilting swings one end of it down onto the target's rim.
        motion.transit(start_tcp[:2], start_tcp[2], yaw=POUR_YAW)
        yaw = lab.tcp_yaw()
        thetas, table = self._tilt_table(pivot, offset, yaw)
        if len(thetas) < 2:
            raise ActionError("motion.unreachable", "the arm cannot tilt the source over this target; move the target closer to the arm")
        theta_reach = float(thetas[-1])

        # A lip that poured in the last few minutes is still wet: flow restarts more easily.
        wet = self.src.lip_wet_t is not None and lab.t_lab - self.src.lip_wet_t < LIP_DRIES_S
        model = PourModel(height_m=self.src.cfg.height_m, radius_m=self.src.cfg.radius_m, liquid=lab.liquid_of(self.src), contents_g=self.src.liquid_g, wet_lip=wet)
        lab.balance.set_filter_mode("dosing")
        b0 = lab.balance.reading.value_g or 0.0
        st: dict[str, Any] = dict(theta=0.0, t=0.0, rate=0.0, prev=0.0, phase="pour", stop=None, onset=None, dry_s=0.0, hold_s=0.0, tilt_max=0.0, hit=None, tapped=False, tap_s=0.0,
                                  flow_peak=0.0, at_stop=None, t_stop=None, drip_from=None, drip=None, kp=self.kp, kd=self.kd)
        estimator = FlowGainEstimator()
        tilts: deque[float] = deque([0.0], maxlen=max(1, round(FLOW_LATENCY_S / lab.control_dt_s)))
        source_before = model.ledger.source_g + model.ledger.film_g
        template = self.src.solution.copy() if self.src.solution is not None else None

        def q_at(theta: float) -> tuple[np.ndarray, np.ndarray]:
            i = min(int(theta / TILT_STEP_RAD), len(thetas) - 2)
            f = (theta - thetas[i]) / TILT_STEP_RAD
            dq = (table[i + 1] - table[i]) / TILT_STEP_RAD
            return table[i] + f * (table[i + 1] - table[i]), dq

        def tick(dt: float) -> bool:
            nonlocal source_before
            st["t"] += dt
            contacts = lab.arm_contacts()
            if contacts:
                st["hit"] = contacts[0]
                return False
            reading = lab.balance.reading.value_g
            reading = st["prev"] if reading is None else reading - b0
            st["rate"] += (((reading - st["prev"]) / dt) - st["rate"]) * min(1.0, dt / RATE_FILTER_S)
            st["prev"] = reading
            if st["onset"] is None and reading > 0.05:
                # The first liquid the balance sees left the lip FLOW_LATENCY_S ago: the tilt
                # then is where the flow began (at the tilt now, a fast wrist is well past it).
                st["onset"] = tilts[0]
            st["flow_peak"] = max(st["flow_peak"], st["rate"])
            q_now, dq = q_at(st["theta"])
            w_lim = tilt_speed_limit(dq)
            if st["phase"] == "pour":
                err = self.mass_g - self.pre_stop_g - reading
                if err <= 0:
                    st["stop"] = "target"
                elif model.ledger.source_g <= 1e-4:
                    st["stop"] = "empty"
                elif st["theta"] >= theta_reach - 1e-6 and st["dry_s"] > 2.0:
                    if not st["tapped"] and model.ledger.source_g > TAP_MIN_G:
                        # The last drops hang in the mouth: tap the wrist, as a technician
                        # taps a tube, then look again.
                        st["phase"], st["tap_s"], st["tapped"] = "tap", 0.0, True
                        model.accel_g = TAP_ACCEL_G
                    else:
                        st["stop"] = "tilt_limit" if theta_reach < MAX_TILT_RAD - 1e-6 else "dry"
                elif st["t"] > POUR_TIMEOUT_S:
                    st["stop"] = "timeout"
                if st["phase"] == "tap":
                    pass
                elif st["stop"] is None:
                    if st["theta"] < self.approach_tilt_rad and st["onset"] is None:
                        # Below the tilt at which the liquid is known to start (experience):
                        # nothing flows yet, so tilt there at full speed.
                        omega = w_lim
                    else:
                        kp, kd = self.kp, self.kd
                        # The tilt the flow now on the balance left the lip at: every pour
                        # fits the liquid's flow gain (reported); adaptive PD also uses it.
                        if st["rate"] > ADAPT_MIN_FLOW_G_S:
                            estimator.add(tilts[0], st["rate"])
                        if self.adapt:
                            # The gains change once the onset surge has passed (the flow fell
                            # to half its peak): re-placing the poles inside the surge would take
                            # away the damping that is braking it.
                            if st["rate"] < 0.5 * st["flow_peak"] or st["kp"] != self.kp:
                                kp, kd = estimator.gains() or (kp, kd)
                            st["kp"], st["kd"] = kp, kd
                        omega = float(np.clip(kp * err - kd * st["rate"], -w_lim, w_lim))
                    st["theta"] = float(np.clip(st["theta"] + omega * dt, 0.0, theta_reach))
                else:
                    st["phase"] = "back"
                    st["at_stop"], st["t_stop"], st["stop_flow"] = reading, st["t"], st["rate"]
                    onset = st["onset"] if st["onset"] is not None else critical_tilt_rad(model.ledger.source_g / model.liquid.density_g_ml * 1e-6, model.height_m, model.radius_m)
                    st["hold"] = max(DRIP_MIN_TILT_RAD + 0.1, min(onset - 0.15, st["theta"]))
            elif st["phase"] == "tap":
                st["tap_s"] += dt
                st["theta"] = theta_reach - TAP_AMPLITUDE_RAD * (1.0 - math.cos(2 * math.pi * TAP_HZ * st["tap_s"])) / 2
                if st["tap_s"] >= TAP_S:
                    model.accel_g = 1.0
                    st["phase"], st["theta"], st["dry_s"] = "pour", theta_reach, 0.0
            elif st["phase"] == "back":
                st["theta"] = max(st["hold"], st["theta"] - w_lim * dt)
                if st["theta"] <= st["hold"] + 1e-9:
                    st["hold_s"] += dt
                    if st["drip_from"] is None and st["hold_s"] >= DRIP_WINDOW_START_S:
                        st["drip_from"] = reading
                    if st["hold_s"] >= self.drain_s:
                        st["phase"] = "upright"
                        if st["drip_from"] is not None:
                            st["drip"] = reading - st["drip_from"]
            else:
                st["theta"] = max(0.0, st["theta"] - w_lim * dt)
            st["tilt_max"] = max(st["tilt_max"], st["theta"])
            tilts.append(st["theta"])
            lab.hold_arm(q_at(st["theta"])[0])

            # Liquid: the measured pose drives the outflow model.
            lip, tilt, lean = self._lip()
            centre_now, rim_now, surface_z = self._target_geometry()
            # Past 90 degrees the "head" is the whole column; the jet leaving the mouth is still
            # only as fast as a head of about the mouth's radius (air has to get in: it glugs).
            head = min(max(model.head_m(tilt), 0.0), self.src.cfg.radius_m)
            v0 = math.sqrt(2 * 9.81 * head) * THROW_FACTOR
            fall_to_rim = max(lip[2] - rim_now, 0.0)
            t_rim = math.sqrt(2 * fall_to_rim / 9.81)
            land = lip[:2] + lean[:2] * v0 * t_rim
            into = float(np.linalg.norm(land - centre_now)) < r_t - 0.002
            on_pan = not into and float(np.linalg.norm(land - np.array(lab.scene.balance_pos))) < sc.PAN_RADIUS_M
            fall = lip[2] - (surface_z if into else sc.BALANCE_TOP_Z if on_pan else 0.0)
            poured0, spilled0 = model.ledger.poured_g, model.ledger.spilled_g
            model.step(dt, tilt, fall, into)
            source_now = model.ledger.source_g + model.ledger.film_g
            out = source_before - source_now
            if out > 0:
                self.src.remove_liquid(out)
            source_before = source_now
            landed = model.ledger.poured_g - poured0
            if landed > 0:
                self.dst.receive_liquid(landed, self.src, template)
            spilled = model.ledger.spilled_g - spilled0
            if spilled > 0:
                lab.spilled_g += spilled
                if on_pan:  # a puddle on the pan: the balance weighs it, the beaker does not hold it
                    lab.pan_spill_g += spilled
            lab.stream_impact_g = model.impact_g
            # "Dry": what still creeps over the lip is below a drop every few seconds.
            st["dry_s"] = st["dry_s"] + dt if model.flow_g_s < DRY_FLOW_G_S else 0.0
            lab.sync_masses()
            return not (st["phase"] == "upright" and st["theta"] <= 0.0 and not model.in_flight)

        lab.advance(POUR_TIMEOUT_S + 30.0, on_tick=tick)
        if model.wet_lip:
            self.src.lip_wet_t = lab.t_lab
        lab.stream_impact_g = 0.0
        lab.balance.set_filter_mode("normal")
        if st["hit"] is not None:
            lab.hold_arm()
            arm_part, other = st["hit"]
            raise ActionError("motion.collision", f"the arm ({arm_part.removeprefix('panda/')}) hit {other} while pouring; the pour was stopped", {"collision": [arm_part, other]})
        # What is left of the lip film ran back into the source when it turned upright.
        lab.advance(0.5)
        motion.move_linear(np.array([start_tcp[0], start_tcp[1], SAFE_Z]))
        fb: dict[str, Any] = {
            "poured_target_g": self.mass_g,
            "stopped": st["stop"],
            # Flow ended at full tilt (or nothing was left): the robot knows the source is
            # empty but for a wetting film of a few 10 mg, whatever it believed was in it.
            "source_empty": st["stop"] in ("dry", "empty"),
            "tilt_max_rad": round(st["tilt_max"], 3),
            "tilt_reach_rad": round(theta_reach, 3),
            "pour_s": round(st["t"], 2),
            # What the balance measured of the flow (the robot's own sensing): the tilt at
            # which the first liquid it saw left the lip, the peak flow, and what still arrived after
            # the wrist began to turn back (in flight, on the lip, the balance's lag).
            "onset_tilt_rad": None if st["onset"] is None else round(st["onset"], 3),
            "flow_peak_g_s": round(st["flow_peak"], 3),
            "stop_reading_g": None if st["at_stop"] is None else round(st["at_stop"], 3),
            "overrun_g": None if st["at_stop"] is None else round(st["prev"] - st["at_stop"], 3),
            "stop_s": None if st["t_stop"] is None else round(st["t_stop"], 2),
            # The flow the balance showed when the wrist turned back: what the overrun grows with.
            "stop_flow_g_s": None if st["t_stop"] is None else round(st["stop_flow"], 3),
            # What the balance saw arrive in the drain hold after its first DRIP_WINDOW_START_S
            # (the lip film dripping in); None for a hold shorter than that.
            "drip_g": None if st["drip"] is None else round(st["drip"], 3),
            "drain_s": round(self.drain_s, 2),
        }
        # The liquid's flow gain near the pouring tilt, fitted to the balance (g/s per rad).
        b = estimator.gain_g_s_rad
        fb["flow_gain_g_s_rad"] = None if b is None else round(b, 1)
        if self.adapt:
            fb["adapted_kp"], fb["adapted_kd"] = round(st["kp"], 5), round(st["kd"], 5)
        return fb


__all__ = ["PourController", "TILT_SPEED_RAD_S", "tilt_speed_limit"]
