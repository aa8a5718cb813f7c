"""The Utah/MIT hand proxy: four finger controllers, guarded moves, contact sensed as tension.

Each finger runs its own controller thread at a fixed rate — the testbed's four 68020s — with a
Cartesian stiffness law on the finger kinematics: the force ``F = K (x_cmd − x)`` at the
fingertip (joint torques ``τ = Jᵀ F``), which the compliant fingertip yields to at a Cartesian
admittance, ``ẋ = A F``, resolved to joint rates by damped least squares, plus a null-space term
turning the last phalange toward the commanded orientation. Moves are guarded against the real
object geometry (sent by the runtime with ``{"op": "object"}``): a fingertip that would enter
the object stops on it — contact sensed as tendon tension, the stiffness force it pushes with —
and a proximal link that meets the object triggers the paper's reflexes: the proximal joints
stiffen (hold) and the distal joints curl. A guarded grasp comes at its site from a pre-grasp
point 3 cm out along the normal, reaches the (virtual-object) site, then creeps along the
approach direction until the tip touches.

Commands: ``object`` (shape, radius, length, hand_frame = T_O_H), ``grasp`` (per finger:
``site`` and ``distal`` in the hand frame, 3×3 ``stiffness`` in N/m, optional ``approach`` and
``standoff`` (the pre-grasp distance, default 3 cm),
``guarded``, ``timeout_s``), ``open`` (every finger, or those named in ``fingers``, back to a
nearly straight posture), ``preshape`` (``postures``: finger name → joint vector, joint-space
moves before a grasp), ``status``.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mansoc.config import hand_model_path, load_hand_model
from mansoc.domain.geometry import Transform
from mansoc.domain.hand import OPEN_POSTURE, FingerSpec, HandModel
from mansoc.domain.objects import SHAPES, Surface, surface_from
from mansoc.io.bus import BusConfig
from mansoc.io.proxies.base import CommandError, Proxy, finite_vector, require

__all__ = ["FingerController", "HandProxy"]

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


@dataclass
class FingerController:
    """One finger's Cartesian stiffness controller (its own thread)."""

    spec: FingerSpec
    rate_hz: float
    get_object: Any  # () -> (Surface, Transform T_H_O) | None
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
            model = self.spec.model
            theta = self.theta
            if target.posture is not None:
                # A coordinated move: every joint arrives together, so the path is the straight
                # line in joint space the runtime checked.
                gap = target.posture - theta
                longest = float(np.abs(gap).max())
                scale = min(1.0, MAX_JOINT_RATE * dt / longest) if longest > 0 else 1.0
                self.theta = model.clip(theta + scale * gap)
                self.error = float(np.linalg.norm(target.posture - self.theta))
                if self.error < 1e-4:
                    self._finish("converged", "none", 0.0)
                return
            rot = self.spec.mount.rotation
            x = self.tip(theta)
            if target.via is not None and float(np.linalg.norm(target.via - x)) < PREGRASP_REACHED:
                target.via = None
            goal = target.site if target.via is None else target.via
            e = goal - x
            force = target.stiffness @ e
            j = model.jacobian(theta)
            # τ = Jᵀ F drives a compliant fingertip: ẋ = A F, resolved to the joints (DLS).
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
            # Null-space motion turning the last phalange toward the commanded direction.
            d_cmd = rot.T @ target.distal
            h = 1e-5
            grad = np.array(
                [
                    (
                        model.distal_direction(theta + h * ei)
                        - model.distal_direction(theta - h * ei)
                    )
                    @ d_cmd
                    / (2 * h)
                    for ei in np.eye(4)
                ]
            )
            jf = j * free
            pinv = np.linalg.pinv(jf)
            rate = rate + ((np.eye(4) - pinv @ jf) @ (2.0 * grad)) * free
            rate = np.clip(rate, -MAX_JOINT_RATE, MAX_JOINT_RATE)
            new = model.clip(theta + rate * dt)
            tip_sd, link_sd = self._penetration(new)
            self.error = float(np.linalg.norm(e))
            if link_sd < 0 or self.contact == "proximal":
                # Reflex, once a proximal link has met the object and until the tip does:
                # stiffen the proximal joints (hold them), curl the distal ones.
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
                return
            if tip_sd < 0:
                self._finish("contact", "tip", float(np.linalg.norm(force)))
                return
            self.theta = new
            # What the joints still free to move can correct: a creep that runs out of the
            # workspace's edge goes on with the part of it the finger can follow.
            e_local = rot.T @ e
            reachable = float(np.linalg.norm(jf @ (pinv @ e_local)))
            creeping = target.travelled > 0 or target.approach is not None
            settled = (reachable if creeping else self.error) < CONVERGED
            if settled and target.via is None:
                if (
                    target.guarded
                    and target.approach is not None
                    and target.travelled < MAX_APPROACH
                ):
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
            self.step(period)
            next_t += period
            self._stop.wait(max(0.0, next_t - time.monotonic()))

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


class HandProxy(Proxy):
    device = "hand"

    def __init__(
        self,
        config: BusConfig,
        model: HandModel | None = None,
        rate_hz: float = 50.0,
        control_hz: float = 200.0,
    ) -> None:
        super().__init__(config, rate_hz)
        self.model = model or load_hand_model(hand_model_path("utah_mit"))
        self._object: tuple[Surface, Transform] | None = None
        self.fingers = {
            spec.name: FingerController(spec, control_hz, lambda: self._object)
            for spec in self.model.fingers
        }

    def start_device(self) -> None:
        for f in self.fingers.values():
            f.start()

    def stop_device(self) -> None:
        for f in self.fingers.values():
            f.stop()

    # -- validation ------------------------------------------------------------------------------
    def _pose(self, value: Any) -> Transform:
        require(isinstance(value, dict), "hand_frame must be {position, quaternion_xyzw}")
        pos = finite_vector(value.get("position"), 3, "hand_frame.position")
        quat = finite_vector(value.get("quaternion_xyzw"), 4, "hand_frame.quaternion_xyzw")
        norm = float(np.linalg.norm(quat))
        require(abs(norm - 1.0) < 1e-3, "hand_frame.quaternion_xyzw must be a unit quaternion")
        return Transform.from_quaternion(np.array(quat) / norm, pos)

    def _positive(self, value: Any, what: str, upper: float) -> float:
        require(
            isinstance(value, int | float) and not isinstance(value, bool),
            f"{what} must be a number",
        )
        v = float(value)
        require(np.isfinite(v) and 0 < v <= upper, f"{what} must be in (0, {upper}]")
        return v

    def validate(self, command: dict[str, Any]) -> dict[str, Any]:
        op = command["op"]
        allowed = {
            "status": {"op"},
            "open": {"op", "timeout_s", "fingers"},
            "preshape": {"op", "timeout_s", "postures"},
            "object": {"op", "shape", "radius", "length", "hand_frame"},
            "grasp": {"op", "fingers", "guarded", "timeout_s"},
        }
        require(op in allowed, f"unknown op {op!r} (the hand takes {', '.join(sorted(allowed))})")
        extra = set(command) - allowed[op]
        require(not extra, f"unknown fields: {', '.join(sorted(extra))}")
        timeout = self._positive(command.get("timeout_s", 5.0), "timeout_s", 30.0)
        if op == "status":
            return {"op": op, "timeout_s": timeout}
        if op == "open":
            names = command.get("fingers", list(self.fingers))
            require(
                isinstance(names, list)
                and 0 < len(names) <= len(self.fingers)
                and all(isinstance(n, str) and n in self.fingers for n in names)
                and len(set(names)) == len(names),
                f"fingers must be distinct names among {', '.join(self.fingers)}",
            )
            # Open: every digit named to a nearly straight posture, a joint-space move.
            opened = {name: OPEN_POSTURE.copy() for name in names}
            return {"op": op, "timeout_s": timeout, "postures": opened}
        if op == "preshape":
            postures = command.get("postures")
            require(
                isinstance(postures, dict) and 0 < len(postures) <= len(self.fingers),
                f"postures must map 1 to {len(self.fingers)} finger names to joint vectors (rad)",
            )
            assert isinstance(postures, dict)
            goals: dict[str, FloatArray] = {}
            for name, q in postures.items():
                require(name in self.fingers, f"postures: unknown finger {name!r}")
                model = self.model.finger(name).model
                theta = np.array(finite_vector(q, 4, f"postures.{name}"))
                require(
                    bool(np.all(theta >= model.joint_min - 1e-9))
                    and bool(np.all(theta <= model.joint_max + 1e-9)),
                    f"postures.{name} is outside the finger's joint limits",
                )
                goals[name] = model.clip(theta)
            return {"op": op, "timeout_s": timeout, "postures": goals}
        if op == "object":
            shape = command.get("shape")
            require(
                isinstance(shape, str) and shape in SHAPES,
                f"shape must be one of {', '.join(map(repr, SHAPES))}",
            )
            dims = {"radius": self._positive(command.get("radius"), "radius", 2.0)}
            if shape == "cylinder" and command.get("length") is not None:
                dims["length"] = self._positive(command.get("length"), "length", 10.0)
            surface = surface_from(str(shape), dims)
            return {
                "op": "object",
                "surface": surface,
                "t_o_h": self._pose(command.get("hand_frame")),
            }
        fingers = command.get("fingers")
        require(
            isinstance(fingers, list) and 0 < len(fingers) <= len(self.fingers),
            f"fingers must be a list of 1 to {len(self.fingers)} finger commands",
        )
        assert isinstance(fingers, list)
        targets: dict[str, FingerTarget] = {}
        guarded = command.get("guarded", True)
        require(isinstance(guarded, bool), "guarded must be true or false")
        for i, f in enumerate(fingers):
            where = f"fingers[{i}]"
            require(isinstance(f, dict), f"{where} must be an object")
            extra = set(f) - {"name", "site", "distal", "stiffness", "approach", "standoff"}
            require(not extra, f"{where}: unknown fields: {', '.join(sorted(extra))}")
            name = f.get("name")
            require(
                isinstance(name, str) and name in self.fingers,
                f"{where}.name must be one of {', '.join(self.fingers)}",
            )
            assert isinstance(name, str)
            require(name not in targets, f"{where}: finger {name} commanded twice")
            site = np.array(finite_vector(f.get("site"), 3, f"{where}.site"))
            require(float(np.linalg.norm(site)) < 1.0, f"{where}.site is beyond the hand's reach")
            distal = np.array(finite_vector(f.get("distal", [1.0, 0.0, 0.0]), 3, f"{where}.distal"))
            require(float(np.linalg.norm(distal)) > 1e-6, f"{where}.distal must not be zero")
            k_rows = f.get("stiffness", [[200.0, 0, 0], [0, 200.0, 0], [0, 0, 200.0]])
            require(isinstance(k_rows, list) and len(k_rows) == 3, f"{where}.stiffness must be 3x3")
            k = np.array([finite_vector(row, 3, f"{where}.stiffness row") for row in k_rows])
            require(np.allclose(k, k.T, atol=1e-9), f"{where}.stiffness must be symmetric")
            eig = np.linalg.eigvalsh(k)
            require(
                eig.min() >= 0 and eig.max() <= MAX_STIFFNESS,
                f"{where}.stiffness eigenvalues must be within [0, {MAX_STIFFNESS:g}] N/m",
            )
            approach = None
            if f.get("approach") is not None:
                a = np.array(finite_vector(f["approach"], 3, f"{where}.approach"))
                require(float(np.linalg.norm(a)) > 1e-6, f"{where}.approach must not be zero")
                approach = a / np.linalg.norm(a)
            spec = self.model.finger(name)
            local = spec.mount.inverse().apply(site)
            if float(np.linalg.norm(local)) > spec.model.reach + 1e-9:
                raise CommandError(f"{where}.site is outside finger {name}'s workspace")
            standoff = PREGRASP
            if f.get("standoff") is not None:
                standoff = f["standoff"]
                require(
                    isinstance(standoff, (int, float))
                    and not isinstance(standoff, bool)
                    and 0.0 <= standoff <= 0.1,
                    f"{where}.standoff must be a distance in [0, 0.1] m",
                )
                standoff = float(standoff)
            via = None if approach is None or standoff == 0 else site - standoff * approach
            targets[name] = FingerTarget(
                site, distal / np.linalg.norm(distal), k, approach, guarded, via=via
            )
        return {"op": "grasp", "targets": targets, "timeout_s": timeout}

    # -- execution -------------------------------------------------------------------------------
    def execute(self, command: dict[str, Any]) -> dict[str, Any]:
        op = command["op"]
        if op == "object":
            surface, t_o_h = command["surface"], command["t_o_h"]
            self._object = (surface, t_o_h.inverse())  # kept as T_H_O
            return {"object": surface.shape_name}
        if op in ("open", "preshape"):
            # Joint-space moves, unguarded (preshape postures come checked clear of the object).
            targets = {
                name: self.fingers[name].joint_target(theta)
                for name, theta in command["postures"].items()
            }
        else:
            targets = command["targets"]
        for name, target in targets.items():
            self.fingers[name].command(target)
        deadline = time.monotonic() + command["timeout_s"]
        for name in targets:
            self.fingers[name].wait(max(0.0, deadline - time.monotonic()))
        for name in targets:
            self.fingers[name].give_up()
        return {"fingers": [self.fingers[name].report() for name in targets]}

    def sensed(self) -> dict[str, Any]:
        return {
            "fingers": [f.report() for f in self.fingers.values()],
            "object": None if self._object is None else self._object[0].shape_name,
        }
