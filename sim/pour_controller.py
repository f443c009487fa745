"""The pour controller: PD on wrist tilt velocity, closed on the balance reading.

The arm holds the source so that it turns about its own lip, which stays ``POUR_CLEARANCE_M``
above the target's opening (a joint-space tilt table from IK, one entry per 0.05 rad). Each
control tick reads the balance (``sim.pour_sensing``), lets the phase under way set the tilt
command (pouring under PD, tapping the last drops out, turning back to drain the lip, turning
upright), sends the joint set-points, and feeds the source's *measured* pose from MuJoCo to the
outflow model (``sim.pouring``): the stream lands in the target, or spills when its landing point
misses the opening.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from sim import scene as sc
from sim.motion import SAFE_Z, ActionError, Motion
from sim.pour_sensing import ADAPT_MIN_FLOW_G_S, FLOW_LATENCY_S, BalanceWatch, FlowGainEstimator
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
DRIP_WINDOW_START_S = 0.5  # what arrives after this much of the drain hold is the lip's drip, s


def tilt_speed_limit(dq_dtheta: np.ndarray) -> float:
    """Fastest tilt rate (rad/s) that keeps every joint within its planning speed limit."""
    need = np.abs(dq_dtheta)
    with np.errstate(divide="ignore"):
        lim = np.where(need > 1e-9, JOINT_SPEED_RAD_S * SPEED_MARGIN / need, np.inf)
    return float(min(TILT_SPEED_RAD_S, lim.min()))


class TiltTable:
    """Joint angles that turn the source about its lip, one entry every ``TILT_STEP_RAD`` from
    upright up to the arm's reach, interpolated in between: solved once before the pour, so a
    control tick costs no IK."""

    def __init__(self, thetas: np.ndarray, qs: np.ndarray) -> None:
        self.thetas, self.qs = thetas, qs

    @classmethod
    def solve(cls, lab: Any, pivot: np.ndarray, offset: np.ndarray, yaw: float) -> TiltTable:
        """IK along the tilt, from the arm's pose now, until the arm cannot follow continuously."""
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
        return cls(np.array(thetas), np.array(qs))

    def __len__(self) -> int:
        return len(self.thetas)

    @property
    def reach_rad(self) -> float:
        """The largest tilt the arm can hold, rad."""
        return float(self.thetas[-1])

    def at(self, theta: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles at tilt ``theta`` (rad) and their derivative along the tilt (per rad)."""
        i = min(int(theta / TILT_STEP_RAD), len(self.thetas) - 2)
        f = (theta - self.thetas[i]) / TILT_STEP_RAD
        dq = (self.qs[i + 1] - self.qs[i]) / TILT_STEP_RAD
        return self.qs[i] + f * (self.qs[i + 1] - self.qs[i]), dq


class Stream:
    """The outflow model, advanced with the source's measured pose, and where its grams go: out
    of the source, into the target, or spilled (on the balance's pan, where it still weighs)."""

    def __init__(self, lab: Any, src: Any, dst: Any, model: PourModel) -> None:
        self.lab, self.src, self.dst, self.model = lab, src, dst, model
        # What lands takes on the source's chemistry (a copy: the source's own keeps changing).
        self.template = src.solution.copy() if src.solution is not None else None
        self._source_before = model.ledger.source_g + model.ledger.film_g

    def advance(self, dt: float, tilt: float, fall_m: float, into: bool, on_pan: bool) -> None:
        ledger = self.model.ledger
        poured0, spilled0 = ledger.poured_g, ledger.spilled_g
        self.model.step(dt, tilt, fall_m, into)
        # The source vessel loses what left it and the lip film, as the model moved it.
        source_now = ledger.source_g + ledger.film_g
        out = self._source_before - source_now
        if out > 0:
            self.src.remove_liquid(out)
        self._source_before = source_now
        landed = ledger.poured_g - poured0
        if landed > 0:
            self.dst.receive_liquid(landed, self.src, self.template)
        spilled = ledger.spilled_g - spilled0
        if spilled > 0:
            self.lab.spilled_g += spilled
            if on_pan:  # a puddle on the pan: the balance weighs it, the beaker does not hold it
                self.lab.pan_spill_g += spilled
        self.lab.stream_impact_g = self.model.impact_g


class Phase(Protocol):
    """One phase of the wrist's motion; each tick it sets the commanded tilt and says which phase
    comes next (itself while it lasts)."""

    def tick(self, pour: PourController, dt: float, reading_g: float, w_lim: float) -> Phase: ...


class Pouring:
    """Tilt under PD on the balance until the target, an empty or dry source, or the timeout."""

    def __init__(self, kp: float, kd: float) -> None:
        self.kp, self.kd = kp, kd  # the gains in use: adaptive PD re-places them
        # Every pour fits the liquid's flow gain (reported); adaptive PD also uses it.
        self.estimator = FlowGainEstimator()
        self.tapped = False

    def tick(self, pour: PourController, dt: float, reading_g: float, w_lim: float) -> Phase:
        err = pour.mass_g - pour.pre_stop_g - reading_g
        source_g = pour.stream.model.ledger.source_g
        reach = pour.table.reach_rad
        if err <= 0:
            return pour.turn_back("target", reading_g)
        if source_g <= 1e-4:
            return pour.turn_back("empty", reading_g)
        if pour.theta >= reach - 1e-6 and pour.dry_s > 2.0:
            if not self.tapped and source_g > TAP_MIN_G:
                # The last drops hang in the mouth: tap the wrist, as a technician taps a tube,
                # then look again.
                self.tapped = True
                pour.stream.model.accel_g = TAP_ACCEL_G
                return Tapping(self)
            return pour.turn_back("tilt_limit" if reach < MAX_TILT_RAD - 1e-6 else "dry", reading_g)
        if pour.t_s > POUR_TIMEOUT_S:
            return pour.turn_back("timeout", reading_g)
        pour.theta = float(np.clip(pour.theta + self._omega(pour, err, w_lim) * dt, 0.0, reach))
        return self

    def _omega(self, pour: PourController, err: float, w_lim: float) -> float:
        """The tilt rate the PD asks for, rad/s, within the joints' speed limit."""
        watch = pour.watch
        if pour.theta < pour.approach_tilt_rad and watch.onset_tilt_rad is None:
            # Below the tilt at which the liquid is known to start (experience): nothing flows
            # yet, so tilt there at full speed.
            return w_lim
        kp, kd = pour.kp, pour.kd
        if watch.rate_g_s > ADAPT_MIN_FLOW_G_S:
            self.estimator.add(watch.tilt_then_rad, watch.rate_g_s)
        if pour.adapt:
            # The gains change once the onset surge has passed (the flow fell to half its
            # peak): re-placing the poles inside the surge would take away the damping that is
            # braking it. Once changed, they follow the fit.
            if watch.rate_g_s < 0.5 * watch.flow_peak_g_s or self.kp != pour.kp:
                kp, kd = self.estimator.gains() or (kp, kd)
            self.kp, self.kd = kp, kd
        return float(np.clip(kp * err - kd * watch.rate_g_s, -w_lim, w_lim))


class Tapping:
    """Tap the wrist at full tilt for ``TAP_S`` (the model sees ``TAP_ACCEL_G``), then pour on."""

    def __init__(self, resume: Pouring) -> None:
        self.resume = resume
        self.tap_s = 0.0

    def tick(self, pour: PourController, dt: float, reading_g: float, w_lim: float) -> Phase:
        self.tap_s += dt
        reach = pour.table.reach_rad
        pour.theta = reach - TAP_AMPLITUDE_RAD * (1.0 - math.cos(2 * math.pi * TAP_HZ * self.tap_s)) / 2
        if self.tap_s < TAP_S:
            return self
        pour.stream.model.accel_g = 1.0
        pour.theta, pour.dry_s = reach, 0.0
        return self.resume


class TurningBack:
    """Why and where the pour stopped, then the turn back to ``hold_rad`` (just below the flow
    threshold) and the drain hold there, in which the balance sees the lip film drip in."""

    def __init__(self, why: str, reading_g: float, t_s: float, flow_g_s: float, hold_rad: float) -> None:
        self.why = why  # target, empty, dry, tilt_limit or timeout
        self.reading_g, self.t_s, self.flow_g_s = reading_g, t_s, flow_g_s  # the balance at the stop
        self.hold_rad = hold_rad
        self.hold_s = 0.0
        self.drip_from_g: float | None = None
        self.drip_g: float | None = None  # what arrived after DRIP_WINDOW_START_S of the hold

    def tick(self, pour: PourController, dt: float, reading_g: float, w_lim: float) -> Phase:
        pour.theta = max(self.hold_rad, pour.theta - w_lim * dt)
        if pour.theta > self.hold_rad + 1e-9:
            return self
        self.hold_s += dt
        if self.drip_from_g is None and self.hold_s >= DRIP_WINDOW_START_S:
            self.drip_from_g = reading_g
        if self.hold_s < pour.drain_s:
            return self
        if self.drip_from_g is not None:
            self.drip_g = reading_g - self.drip_from_g
        return Upright()


class Upright:
    """Turn upright at full speed; the pour ends there once nothing is still falling."""

    def tick(self, pour: PourController, dt: float, reading_g: float, w_lim: float) -> Phase:
        pour.theta = max(0.0, pour.theta - w_lim * dt)
        return self


class PourController:
    """One pour; :meth:`run` returns the action's feedback or raises ``ActionError``.

    ``run`` brings the source's lip over the target, solves the tilt table, then advances the lab
    tick by tick through the phases (:class:`Pouring`, :class:`Tapping`, :class:`TurningBack`,
    :class:`Upright`), each of which sets the commanded tilt ``theta`` (rad).
    """

    # Built by ``run`` for the pour under way.
    table: TiltTable
    watch: BalanceWatch
    stream: Stream
    pouring: Pouring
    phase: Phase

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
        # The pour's state while it runs.
        self.theta = 0.0  # commanded tilt, rad
        self.t_s = 0.0  # since the tilt began, s
        self.tilt_max = 0.0
        self.dry_s = 0.0  # how long the lip has been dry, s
        self.hit: tuple[str, str] | None = None  # (arm part, what it touched)
        self.stop: TurningBack | None = None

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

    def _landing(self, model: PourModel) -> tuple[float, float, bool, bool]:
        """Where the stream leaving the lip lands, from the measured pose: (tilt from upright,
        rad; fall to where it lands, m; into the target's opening; onto the balance's pan)."""
        lip, tilt, lean = self._lip()
        centre, rim_z, surface_z = self._target_geometry()
        # Past 90 degrees the "head" is the whole column; the jet leaving the mouth is still only
        # as fast as a head of about the mouth's radius (air has to get in: it glugs).
        head = min(max(model.head_m(tilt), 0.0), self.src.cfg.radius_m)
        v0 = math.sqrt(2 * 9.81 * head) * THROW_FACTOR
        fall_to_rim = max(lip[2] - rim_z, 0.0)
        t_rim = math.sqrt(2 * fall_to_rim / 9.81)
        land = lip[:2] + lean[:2] * v0 * t_rim
        into = float(np.linalg.norm(land - centre)) < self.dst.cfg.radius_m - 0.002
        on_pan = not into and float(np.linalg.norm(land - np.array(self.lab.scene.balance_pos))) < sc.PAN_RADIUS_M
        fall = lip[2] - (surface_z if into else sc.BALANCE_TOP_Z if on_pan else 0.0)
        return tilt, fall, into, on_pan

    # -- the skill ------------------------------------------------------------------------------

    def run(self) -> dict[str, Any]:
        lab = self.lab
        if self.src.liquid_g <= 1e-6:
            raise ActionError("pour.empty", f"{self.held} is empty")
        start_tcp = self._approach()
        # A lip that poured in the last few minutes is still wet: flow restarts more easily.
        wet = self.src.lip_wet_t is not None and lab.t_lab - self.src.lip_wet_t < LIP_DRIES_S
        model = PourModel(height_m=self.src.cfg.height_m, radius_m=self.src.cfg.radius_m, liquid=lab.liquid_of(self.src), contents_g=self.src.liquid_g, wet_lip=wet)
        lab.balance.set_filter_mode("dosing")
        self.watch = BalanceWatch(lab.balance.reading.value_g or 0.0, max(1, round(FLOW_LATENCY_S / lab.control_dt_s)))
        self.stream = Stream(lab, self.src, self.dst, model)
        self.pouring = Pouring(self.kp, self.kd)
        self.phase = self.pouring
        lab.advance(POUR_TIMEOUT_S + 30.0, on_tick=self._tick)
        if model.wet_lip:
            self.src.lip_wet_t = lab.t_lab
        lab.stream_impact_g = 0.0
        lab.balance.set_filter_mode("normal")
        if self.hit is not None:
            lab.hold_arm()
            arm_part, other = self.hit
            raise ActionError("motion.collision", f"the arm ({arm_part.removeprefix('panda/')}) hit {other} while pouring; the pour was stopped", {"collision": [arm_part, other]})
        # What is left of the lip film ran back into the source when it turned upright.
        lab.advance(0.5)
        self.motion.move_linear(np.array([start_tcp[0], start_tcp[1], SAFE_Z]))
        return self._feedback()

    def _approach(self) -> np.ndarray:
        """Bring the source's lip over the target and solve the tilt table; returns the tool
        position the pour started from (m)."""
        centre, rim_z, _ = self._target_geometry()
        # Where the lip should be: over the opening, a little on the far side from where the
        # stream is thrown (the source leans toward -x), so the throw still lands inside.
        pivot = np.array([centre[0] + 0.4 * self.dst.cfg.radius_m, centre[1], rim_z + POUR_CLEARANCE_M])
        top, _ = self._source_axis()
        offset = (top - self.lab.tcp_pos()) + np.array([-self.src.cfg.radius_m, 0.0, 0.0])
        start_tcp = pivot - offset
        # The hand is 0.2 m wide across the fingers: turn that side across the tilt plane, or
        # tilting swings one end of it down onto the target's rim.
        self.motion.transit(start_tcp[:2], start_tcp[2], yaw=POUR_YAW)
        self.table = TiltTable.solve(self.lab, pivot, offset, self.lab.tcp_yaw())
        if len(self.table) < 2:
            raise ActionError("motion.unreachable", "the arm cannot tilt the source over this target; move the target closer to the arm")
        return start_tcp

    def _tick(self, dt: float) -> bool:
        """One control tick: read the balance, let the phase set the tilt, move the arm, then
        move the liquid by the pose MuJoCo measured. False ends the pour."""
        lab, model = self.lab, self.stream.model
        self.t_s += dt
        contacts = lab.arm_contacts()
        if contacts:
            self.hit = contacts[0]
            return False
        if lab.hand.dropped() or lab.hand.slipped():
            return False  # the source is going: stop tilting (the action reports it, sim.grasp)
        reading = self.watch.read(lab.balance.reading.value_g, dt)
        _, dq = self.table.at(self.theta)
        self.phase = self.phase.tick(self, dt, reading, tilt_speed_limit(dq))
        self.tilt_max = max(self.tilt_max, self.theta)
        self.watch.record_tilt(self.theta)
        lab.hold_arm(self.table.at(self.theta)[0])
        self.stream.advance(dt, *self._landing(model))
        # "Dry": what still creeps over the lip is below a drop every few seconds.
        self.dry_s = self.dry_s + dt if model.flow_g_s < DRY_FLOW_G_S else 0.0
        lab.sync_masses()
        return not (isinstance(self.phase, Upright) and self.theta <= 0.0 and not model.in_flight)

    def turn_back(self, why: str, reading_g: float) -> TurningBack:
        """End the flow: the wrist turns back to just below where the flow began (the onset the
        balance saw, else the model's critical tilt), and no lower than the lip still drips."""
        model = self.stream.model
        onset = self.watch.onset_tilt_rad
        if onset is None:
            onset = critical_tilt_rad(model.ledger.source_g / model.liquid.density_g_ml * 1e-6, model.height_m, model.radius_m)
        hold = max(DRIP_MIN_TILT_RAD + 0.1, min(onset - 0.15, self.theta))
        self.stop = TurningBack(why, reading_g, self.t_s, self.watch.rate_g_s, hold)
        return self.stop

    def _feedback(self) -> dict[str, Any]:
        stop, watch = self.stop, self.watch
        fb: dict[str, Any] = {
            "poured_target_g": self.mass_g,
            "stopped": None if stop is None else stop.why,
            # Flow ended at full tilt (or nothing was left): the robot knows the source is
            # empty but for a wetting film of a few 10 mg, whatever it believed was in it.
            "source_empty": stop is not None and stop.why in ("dry", "empty"),
            "tilt_max_rad": round(self.tilt_max, 3),
            "tilt_reach_rad": round(self.table.reach_rad, 3),
            "pour_s": round(self.t_s, 2),
            # What the balance measured of the flow (the robot's own sensing): the tilt at
            # which the first liquid it saw left the lip, the peak flow, and what still arrived after
            # the wrist began to turn back (in flight, on the lip, the balance's lag).
            "onset_tilt_rad": None if watch.onset_tilt_rad is None else round(watch.onset_tilt_rad, 3),
            "flow_peak_g_s": round(watch.flow_peak_g_s, 3),
            "stop_reading_g": None if stop is None else round(stop.reading_g, 3),
            "overrun_g": None if stop is None else round(watch.reading_g - stop.reading_g, 3),
            "stop_s": None if stop is None else round(stop.t_s, 2),
            # The flow the balance showed when the wrist turned back: what the overrun grows with.
            "stop_flow_g_s": None if stop is None else round(stop.flow_g_s, 3),
            # What the balance saw arrive in the drain hold after its first DRIP_WINDOW_START_S
            # (the lip film dripping in); None for a hold shorter than that.
            "drip_g": None if stop is None or stop.drip_g is None else round(stop.drip_g, 3),
            "drain_s": round(self.drain_s, 2),
        }
        # The liquid's flow gain near the pouring tilt, fitted to the balance (g/s per rad).
        b = self.pouring.estimator.gain_g_s_rad
        fb["flow_gain_g_s_rad"] = None if b is None else round(b, 1)
        if self.adapt:
            fb["adapted_kp"], fb["adapted_kd"] = round(self.pouring.kp, 5), round(self.pouring.kd, 5)
        return fb


__all__ = ["PourController", "TILT_SPEED_RAD_S", "tilt_speed_limit"]
