"""One Utah/MIT finger's controller, as the hand proxy runs it (its own thread).

A Cartesian stiffness law on the finger kinematics: the force ``F = K (x_cmd − x)`` at the
fingertip (joint torques ``τ = Jᵀ F``), which the compliant fingertip yields to at a Cartesian
admittance, ``ẋ = A F``, resolved to joint rates by damped least squares (a joint held at its
limit drops out of the solve), plus a null-space term turning the last phalange toward the
commanded orientation. Moves are guarded against the object geometry: a fingertip that would
enter the object stops on it — contact sensed as tendon tension, the stiffness force it pushes
with — and a proximal link that meets the object triggers the paper's reflexes: the proximal
joints stiffen (hold) and the distal joints curl. A guarded move comes at its site from a
pre-grasp point out along the normal, reaches the (virtual-object) site, then creeps along the
approach direction until the tip touches. A joint-space move (``posture``) takes every joint
along the straight line to its goal, arriving together.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mansoc.domain.hand import FingerSpec

__all__ = ["FingerController", "FingerTarget"]

FloatArray = NDArray[np.float64]

MAX_STIFFNESS = 2000.0  # N/m: stable at the controller rate with the admittance below
ADMITTANCE = 0.2  # m/s per N: how fast the compliant fingertip yields to the stiffness force
DAMPING = 0.01  # m, damped least squares near singular postures
MAX_JOINT_RATE = 3.0  # rad/s
CURL_RATE = 1.0  # rad/s, distal curl reflex
APPROACH_SPEED = 0.02  # m/s, guarded creep
MAX_APPROACH = 0.012  # m
CONVERGED = 0.0005  # m
PAD = 0.4  # the distal phalange's last 40 %: a touch there is a fingertip contact
PREGRASP = 0.03  # m: fingers come at their sites from this far out along the normal
PREGRASP_REACHED = 0.003  # m


@dataclass
class FingerTarget:
    site: FloatArray
    distal: FloatArray
    stiffness: FloatArray
    approach: FloatArray | None
    guarded: bool
    travelled: float = 0.0
    via: FloatArray | None = None  # pre-grasp point, outside the object along −approach
    posture: FloatArray | None = None  # a joint-space goal instead (opening the hand)
    force: FloatArray | None = None  # the grip once in contact (N, hand frame; physics only)


@dataclass
class FingerController:
    """One finger's Cartesian stiffness controller (its own thread)."""

    spec: FingerSpec
    rate_hz: float
    get_object: Any  # () -> (Surface, Transform T_H_O) | None
    time_scale: float = 1.0  # simulated seconds per wall second (steps of 1/rate_hz each)
    theta: FloatArray = field(init=False)
    target: FingerTarget | None = None
    status: str = "idle"  # idle | moving | converged | contact | blocked
    contact: str = "none"  # none | tip | proximal
    tension: float = 0.0
    error: float = 0.0
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _done: threading.Event = field(default_factory=threading.Event)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None
    _reported: tuple[FloatArray, list[float], list[float]] | None = None
    _due: float = 0.0  # simulated time owed by the wall periods so far (s)

    def __post_init__(self) -> None:
        self.theta = self.spec.model.joint_nominal.copy()
        self._done.set()

    # -- commands ------------------------------------------------------------------------------
    def joint_target(self, theta: FloatArray) -> FingerTarget:
        """A coordinated joint-space move to ``theta`` (no stiffness, no guard)."""
        return FingerTarget(
            self.tip(theta),
            self.spec.mount.apply_vector(np.array([1.0, 0.0, 0.0])),
            np.zeros((3, 3)),
            None,
            False,
            posture=theta,
        )

    def command(self, target: FingerTarget) -> None:
        with self._lock:
            self.target = target
            self.status, self.contact, self.tension = "moving", "none", 0.0
            self._done.clear()

    def wait(self, timeout: float) -> bool:
        return self._done.wait(timeout)

    def start(self) -> None:
        self._thread = threading.Thread(
            target=self._run, name=f"finger-{self.spec.name}", daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)

    # -- the control law -------------------------------------------------------------------------
    def tip(self, theta: FloatArray) -> FloatArray:
        return self.spec.mount.apply(self.spec.model.fk(theta))

    def _penetration(self, theta: FloatArray) -> tuple[float, float]:
        """Signed distance (min) to the object of the fingertip — its pad, the distal
        phalange's last ``PAD`` — and of the links proximal to it."""
        obj = self.get_object()
        if obj is None:
            return (np.inf, np.inf)
        surface, t_h_o = obj
        pts_h = self.spec.mount.apply(self.spec.model.joint_points(theta))
        pts_o = t_h_o.inverse().apply(pts_h)
        t = np.linspace(0.0, 1.0, 6)[None, :, None]
        starts, ends = pts_o[:-1, None, :], pts_o[1:, None, :]
        reach = np.ones((len(pts_o) - 1, 1, 1))
        reach[-1] = 1.0 - PAD
        links = (starts + reach * t * (ends - starts)).reshape(-1, 3)
        pad = pts_o[-2] + np.linspace(1.0 - PAD, 1.0, 5)[:, None] * (pts_o[-1] - pts_o[-2])
        return float(surface.signed_distance(pad).min()), float(
            surface.signed_distance(links).min()
        )

    def step(self, dt: float) -> None:
        with self._lock:
            target = self.target
            if target is None or self.status not in ("moving",):
                return
            if target.posture is not None:
                self._joint_step(target.posture, dt)
                return
            theta = self.theta
            x = self.tip(theta)
            if target.via is not None and float(np.linalg.norm(target.via - x)) < PREGRASP_REACHED:
                target.via = None
            goal = target.site if target.via is None else target.via
            e = goal - x
            force = target.stiffness @ e
            rate, jf, pinv = self._resolved_rates(theta, force, target.distal)
            new = self.spec.model.clip(theta + rate * dt)
            tip_sd, link_sd = self._penetration(new)
            self.error = float(np.linalg.norm(e))
            if link_sd < 0 or self.contact == "proximal":
                self._reflex(theta, force, dt)
                return
            if tip_sd < 0:
                self._finish("contact", "tip", float(np.linalg.norm(force)))
                return
            self.theta = new
            # What the joints still free to move can correct: a creep that runs out of the
            # workspace's edge goes on with the part of it the finger can follow.
            reachable = float(np.linalg.norm(jf @ (pinv @ (self.spec.mount.rotation.T @ e))))
            self._settle(target, reachable, force, dt)

    def _joint_step(self, posture: FloatArray, dt: float) -> None:
        """A coordinated move: every joint arrives together, so the path is the straight line
        in joint space the runtime checked."""
        gap = posture - self.theta
        longest = float(np.abs(gap).max())
        scale = min(1.0, MAX_JOINT_RATE * dt / longest) if longest > 0 else 1.0
        self.theta = self.spec.model.clip(self.theta + scale * gap)
        self.error = float(np.linalg.norm(posture - self.theta))
        if self.error < 1e-4:
            self._finish("converged", "none", 0.0)

    def _resolved_rates(
        self, theta: FloatArray, force: FloatArray, distal: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Joint rates of the compliant fingertip (τ = Jᵀ F: ẋ = A F, resolved by damped least
        squares) plus null-space motion turning the last phalange toward ``distal``; with the
        Jacobian of the joints left free and its pseudo-inverse."""
        model, rot = self.spec.model, self.spec.mount.rotation
        j = model.jacobian(theta)
        xdot = ADMITTANCE * (rot.T @ force)
        # A joint held at its limit by the motion asked of it drops out of the solve, so
        # the others make up the motion (a site at the workspace's edge is still reached).
        free = np.ones(4, dtype=bool)
        for _ in range(4):
            jf = j * free
            rate = jf.T @ np.linalg.solve(jf @ jf.T + DAMPING**2 * np.eye(3), xdot)
            held = free & (
                ((theta <= model.joint_min + 1e-9) & (rate < 0))
                | ((theta >= model.joint_max - 1e-9) & (rate > 0))
            )
            if not held.any():
                break
            free &= ~held
        d_cmd = rot.T @ distal
        h = 1e-5
        grad = np.array(
            [
                (model.distal_direction(theta + h * ei) - model.distal_direction(theta - h * ei))
                @ d_cmd
                / (2 * h)
                for ei in np.eye(4)
            ]
        )
        jf = j * free
        pinv = np.asarray(np.linalg.pinv(jf), dtype=float)
        rate = rate + ((np.eye(4) - pinv @ jf) @ (2.0 * grad)) * free
        return np.clip(rate, -MAX_JOINT_RATE, MAX_JOINT_RATE), jf, pinv

    def _reflex(self, theta: FloatArray, force: FloatArray, dt: float) -> None:
        """Once a proximal link has met the object and until the tip does: stiffen the
        proximal joints (hold them), curl the distal ones."""
        model = self.spec.model
        self.contact = "proximal"
        curled = theta.copy()
        curled[2:] = np.minimum(curled[2:] + CURL_RATE * dt, model.joint_max[2:])
        tip_c, link_c = self._penetration(curled)
        if tip_c < 0:
            self._finish("contact", "tip", float(np.linalg.norm(force)))
        elif link_c < 0 or np.allclose(curled, theta):
            self._finish("blocked", "proximal", float(np.linalg.norm(force)))
        else:
            self.theta = curled

    def _settle(self, target: FingerTarget, reachable: float, force: FloatArray, dt: float) -> None:
        """At the goal: creep on along the approach (a guarded move) or finish."""
        creeping = target.travelled > 0 or target.approach is not None
        settled = (reachable if creeping else self.error) < CONVERGED
        if not settled or target.via is not None:
            return
        if target.guarded and target.approach is not None and target.travelled < MAX_APPROACH:
            step = APPROACH_SPEED * dt
            target.site = target.site + step * target.approach
            target.travelled += step
        elif target.guarded and target.approach is not None:
            self._finish("blocked", "none", 0.0)  # crept the whole way, touched nothing
        else:
            self._finish("converged", "none", float(np.linalg.norm(force)))

    def give_up(self) -> None:
        """A move still running at its command's timeout ends as blocked."""
        with self._lock:
            if self.status == "moving":
                self._finish("blocked", self.contact, self.tension)

    def _finish(self, status: str, contact: str, tension: float) -> None:
        self.status, self.contact, self.tension = status, contact, tension
        self._done.set()

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.tick(period)
            next_t += period
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def tick(self, period: float) -> None:
        """One wall period: the steps of ``period`` the simulated time owes (``time_scale`` a
        period on average: faster than real time is more steps, never longer ones)."""
        self._due += period * self.time_scale
        while self._due >= period and not self._stop.is_set():
            self.step(period)
            self._due -= period

    def report(self) -> dict[str, Any]:
        with self._lock:
            theta = self.theta
            if self._reported is None or self._reported[0] is not theta:
                # The posture is replaced, never changed in place: its tip is worked out once
                # (a status and every state sample ask for it).
                self._reported = (theta, theta.tolist(), self.tip(theta).tolist())
            _, joints, tip = self._reported
            return {
                "name": self.spec.name,
                "joints": list(joints),
                "tip": list(tip),
                "status": self.status,
                "contact": self.contact,
                "tension": self.tension,
                "error": self.error,
            }
