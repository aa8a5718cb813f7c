"""A grasp scene in MuJoCo: the hand's fingers as Cartesian stiffness controllers, stepped in
real time on a thread of its own, and what the hand senses.

Each finger is driven as the paper's Cartesian stiffness controller: joint torques
``τ = Jᵀ (K (x_cmd − x) − D ẋ + f) + b`` — ``J`` MuJoCo's fingertip Jacobian, ``K`` the
commanded stiffness, ``f`` the commanded grip (the force the fingertip is to apply to the
object), ``b`` the bias forces (gravity, Coriolis) the controller cancels — clipped to the
hand's torque limits. The commanded point ``x_cmd`` moves to the target at a bounded speed, by
way of a pre-grasp point when one is given; a guarded move then creeps along the approach until
the fingertip senses the object. A joint-space move (opening, a preshape) is a joint PD along
the straight line to its goal.

Contact is sensed two ways, both reported: from MuJoCo's contact list (which link touches the
object, where, with what normal force — a touch on the distal phalange's last 40 % is a
fingertip contact) and, as the paper's hand does without taction, from the joint-torque residual
``Jᵀ``-mapped back to a fingertip force (the tendon tensions a commanded posture does not
explain). An unexpected contact on a proximal phalange during a guarded move is the paper's
reflex: the proximal joints are held where they are and the distal ones curl until the
fingertip touches (``contact``) or they reach their limits (``blocked``). The object starts in a
fixture (a weld) and is released when the hand first takes its weight (:meth:`SimWorld.release`).

The palm hangs on the arm (a weld to a mocap body, :mod:`~mansoc.io.proxies.sim.mjcf`):
:meth:`SimWorld.move_palm` takes the arm's hand frame to a new pose with bounded speed and
acceleration — an arm's sampled state would otherwise jerk it — and every finger's command,
being the hand's, goes with it: the set-points, sites, stiffnesses and grips are kept in the
world and re-anchored by the arm's motion at each step it moves. What the hand senses in its own
frame (fingertips) is in the palm's frame as simulated.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from mansoc.domain.geometry import Transform
from mansoc.domain.hand import HandModel
from mansoc.io.proxies.sim.mjcf import SimObject, scene_mjcf

__all__ = ["SimTarget", "SimWorld", "SimulationDiverged"]

FloatArray = NDArray[np.float64]

CART_SPEED = 0.10  # m/s: the commanded point's top speed
APPROACH_SPEED = 0.02  # m/s: a guarded creep
FOLLOW_SPEED = 0.03  # m/s: a held contact's top speed (the object carried along)
GRIP_RAMP = 0.05  # s: a held contact's grip changes over at least this long
GRIP_STEADY = 0.05  # N: a grip that changes by less is not ramped (nor waited for)
MAX_APPROACH = 0.012  # m: how far a guarded move creeps past its site before it gives up
SLOW = 0.006  # m: a guarded move's last stretch to its site is at the creep's speed
JOINT_SPEED = 3.0  # rad/s
CURL_RATE = 1.0  # rad/s: the reflex's distal curl
JOINT_KP, JOINT_KD = 3.0, 0.08  # N·m/rad, N·m·s/rad
CART_DAMPING = 2.0  # N·s/m
NULL_GAIN, NULL_DAMPING = 0.2, 0.01  # N·m, N·m·s/rad: the self-motion toward the distal command
POSTURE_EVERY = 4  # control steps between updates of the null-space term
CONVERGED = 0.0005  # m
TOUCH = 0.05  # N: the least normal force that counts as a touch
SEATED = 0.3  # N: a guarded move ends once its fingertip presses this hard
_AXES = np.arange(3)  # a contact force's normal and two tangential components
PAD = 0.4  # the distal phalange's last 40 %: a touch there is a fingertip contact
PALM_SPEED, PALM_ACCEL = 0.1, 0.5  # m/s, m/s²: the arm carrying the object (gently)
PALM_TURN, PALM_TURN_ACCEL = 1.0, 10.0  # rad/s, rad/s²
XYZW = [1, 2, 3, 0]  # MuJoCo's quaternions are (w, x, y, z)
PALM_THERE = 1e-9  # m or rad: a palm this close to its goal is there (round-off is no move)


class SimulationDiverged(ValueError):
    """The simulated state is no longer finite: nothing of it can be reported."""


@dataclass
class SimTarget:
    """One finger's command, in the world frame (the object's frame at the start)."""

    site: FloatArray | None = None
    stiffness: FloatArray = field(default_factory=lambda: np.zeros((3, 3)))
    force: FloatArray = field(default_factory=lambda: np.zeros(3))
    approach: FloatArray | None = None
    guarded: bool = False
    via: FloatArray | None = None
    posture: FloatArray | None = None
    distal: FloatArray | None = None  # the last phalange's commanded direction (world frame)

    def moved(self, by: Transform) -> SimTarget:
        """The same command moved rigidly by ``by`` (points, directions, the stiffness)."""
        r = by.rotation
        return SimTarget(
            site=None if self.site is None else by.apply(self.site),
            stiffness=r @ self.stiffness @ r.T,
            force=r @ self.force,
            approach=None if self.approach is None else r @ self.approach,
            guarded=self.guarded,
            via=None if self.via is None else by.apply(self.via),
            posture=self.posture,
            distal=None if self.distal is None else r @ self.distal,
        )


@dataclass(frozen=True)
class _Touch:
    """One contact of a finger link with the object (world frame; the normal into the
    object, the force the finger applies to it)."""

    finger: str
    link: int
    tip: bool
    point: FloatArray
    normal: FloatArray
    force: FloatArray
    normal_force: float


@dataclass
class _Finger:
    name: str
    qpos: list[int]
    dofs: list[int]
    motors: list[int]
    site: int
    geoms: dict[int, int]  # geom id → link (1..3)
    distal: float  # m, the distal phalange's length (its last PAD is the fingertip)
    base: FloatArray  # the finger base frame's rotation in the world
    curl_limit: FloatArray  # the distal joints' upper limits (rad): where a curl ends
    target: SimTarget | None = None
    x_cmd: FloatArray | None = None
    q_cmd: FloatArray | None = None
    waypoint: int = 0  # 0: via, 1: site, 2: creeping
    crept: float = 0.0
    status: str = "idle"
    contact: str = "none"
    tension: float = 0.0
    error: float = 0.0
    gripping: bool = False  # it has touched the object under a grip: the grip stays on
    following: bool = False  # it follows a held contact: done when the commanded point arrives
    curling: bool = False  # the reflex: proximal joints held, the distal ones curling
    posture_tau: FloatArray | None = None  # the null-space torque, held between updates
    posture_age: int = 0
    grip: FloatArray = field(default_factory=lambda: np.zeros(3))  # the grip applied now (N)
    grip_from: FloatArray = field(default_factory=lambda: np.zeros(3))  # ... when commanded
    path: tuple[FloatArray, float, float] | None = None  # a follow's start, start time, duration
    done: threading.Event = field(default_factory=threading.Event)


class SimWorld:
    """The scene of one object and the hand (see the module doc)."""

    def __init__(
        self,
        hand: HandModel,
        obj: SimObject,
        t_o_h: Transform,
        *,
        gravity: tuple[float, float, float] = (0.0, 0.0, -9.81),
        timestep: float = 0.001,
        postures: dict[str, FloatArray] | None = None,
    ) -> None:
        self.hand, self.obj, self.t_o_h = hand, obj, t_o_h
        self.model = mujoco.MjModel.from_xml_string(
            scene_mjcf(hand, obj, t_o_h, gravity=gravity, timestep=timestep)
        )
        self.data = mujoco.MjData(self.model)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._object = self.model.body("object").id
        # The object's geoms: one for a shape, a mesh's convex parts (mjcf.py).
        self._is_object = self.model.geom_bodyid == self._object  # by geom id
        self.fingers: dict[str, _Finger] = {}
        for spec in hand.fingers:
            n = spec.name
            joints = [self.model.joint(f"{n}_j{k}").id for k in range(4)]
            self.fingers[n] = _Finger(
                n,
                [int(self.model.jnt_qposadr[j]) for j in joints],
                [int(self.model.jnt_dofadr[j]) for j in joints],
                [self.model.actuator(f"{n}_m{k}").id for k in range(4)],
                self.model.site(f"{n}_tip").id,
                {self.model.geom(f"{n}_link{k}").id: k for k in (1, 2, 3)},
                float(spec.model.links[2]),
                t_o_h.rotation @ spec.mount.rotation,
                np.asarray(spec.model.joint_max[2:], dtype=float),
            )
            theta = (postures or {}).get(n, spec.model.joint_nominal)
            self.data.qpos[self.fingers[n].qpos] = theta
            self.fingers[n].q_cmd = np.array(theta, dtype=float)
            self.fingers[n].done.set()
        mujoco.mj_forward(self.model, self.data)
        self._owner = {g: (f, link) for f in self.fingers.values() for g, link in f.geoms.items()}
        self._limits = np.array(hand.body.joint_torque_max)
        self._jac = np.zeros((3, self.model.nv))
        self._arm = int(self.model.body_mocapid[self.model.body("arm").id])
        self._palm = self.model.body("palm").id
        self._palm_goal: Transform | None = None
        self._palm_v, self._palm_w = np.zeros(3), np.zeros(3)
        self.released = False
        self.steps = 0
        # Commands change what the hand reports between steps: a sample is of both.
        self._changes = 0
        self._sample: tuple[tuple[int, int], dict[str, Any]] | None = None
        self._contacts: tuple[int, list[_Touch]] | None = None

    # -- commands -------------------------------------------------------------------------------
    def command(self, name: str, target: SimTarget) -> None:
        """A new target for finger ``name``. A finger that holds a contact follows the new
        site with its grip (:meth:`_cartesian`), from where its set-point was (after a guarded
        move, just inside the touch, by the seating force); one that changes neither site nor
        grip is done at once."""
        with self._lock:
            self._changes += 1
            f = self.fingers[name]
            # Gripping: a flicker of the contact at this moment does not make it a new move.
            holding = f.contact == "tip" or f.gripping
            if holding and not target.guarded and target.site is not None:
                base = self.data.site_xpos[f.site].copy() if f.x_cmd is None else f.x_cmd
                f.target, f.waypoint, f.crept, f.following = target, 1, 0.0, True
                f.x_cmd = base.copy()
                f.grip_from = f.grip.copy()
                length = float(np.linalg.norm(target.site - base))
                change = float(np.linalg.norm(target.force - f.grip))
                ramp = GRIP_RAMP if change > GRIP_STEADY else 0.0
                duration = max(length / FOLLOW_SPEED, ramp)
                f.path = (base.copy(), float(self.data.time), max(duration, 1e-9))
                if duration == 0.0:  # the same site and grip: nothing to wait for
                    f.status, f.error = "contact", 0.0
                    f.done.set()
                    return
                f.status, f.error = "moving", 0.0
                f.done.clear()
                return
            f.target, f.waypoint, f.crept = target, 0 if target.via is not None else 1, 0.0
            f.status, f.contact, f.error = "moving", "none", 0.0
            f.gripping = f.following = f.curling = False
            f.x_cmd = self.data.site_xpos[f.site].copy()
            f.q_cmd = self.data.qpos[f.qpos].copy()
            f.done.clear()

    def wait(self, name: str, timeout: float) -> bool:
        return self.fingers[name].done.wait(timeout)

    def give_up(self, name: str) -> None:
        with self._lock:
            self._changes += 1
            f = self.fingers[name]
            if not f.done.is_set():
                f.status = "blocked" if f.curling else "timeout"
                f.curling = False
                f.x_cmd = self.data.site_xpos[f.site].copy()
                f.done.set()

    def settle(self, seconds: float, timeout: float = 5.0) -> None:
        """Wait until ``seconds`` of simulated time have gone by."""
        until = self.steps + round(seconds / float(self.model.opt.timestep))
        deadline = time.monotonic() + timeout
        while self.steps < until and time.monotonic() < deadline:
            time.sleep(0.002)

    def move_palm(self, goal: Transform) -> None:
        """The palm (the hand frame, world) to ``goal``, from the next step on (module doc)."""
        with self._lock:
            self._palm_goal = goal

    @property
    def palm_moving(self) -> bool:
        return self._palm_goal is not None

    def release(self) -> None:
        """The fixture lets the object go: from now on the hand holds it."""
        with self._lock:
            self.data.eq_active[0] = 0
            self.released = True
            self._changes += 1

    # -- running --------------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="mujoco", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)

    def _run(self) -> None:
        dt = float(self.model.opt.timestep)
        start, first = time.monotonic(), self.steps
        while not self._stop.is_set():
            self.advance(2)  # fresh for every state sample at 500 Hz
            with self._lock:
                self._take_sample()
            ahead = start + (self.steps - first) * dt - time.monotonic()
            # Real time, not faster: it stands in for a hand. Behind it, it still lets the
            # state publisher and the commands take the lock between two steps.
            time.sleep(max(ahead, 0.0))

    def advance(self, steps: int) -> None:
        """``steps`` control and physics steps (the thread's, or a test's own)."""
        for _ in range(steps):
            with self._lock:
                if self._palm_goal is not None:
                    self._palm_step(float(self.model.opt.timestep))
                self._control()
                mujoco.mj_step(self.model, self.data)
                self.steps += 1

    # -- the palm -------------------------------------------------------------------------------
    def _palm_step(self, dt: float) -> None:
        """One step of the palm toward its goal: speed toward it as fast as it can still stop
        there, within the speed and acceleration bounds."""
        goal, now = self._palm_goal, self.t_o_h
        assert goal is not None
        gap = goal.translation - now.translation
        turn = Rotation.from_matrix(goal.rotation @ now.rotation.T).as_rotvec()
        move, self._palm_v, moved_there = _step(self._palm_v, gap, PALM_SPEED, PALM_ACCEL, dt)
        spin, self._palm_w, turned_there = _step(self._palm_w, turn, PALM_TURN, PALM_TURN_ACCEL, dt)
        if moved_there and turned_there:
            self._palm_goal = None
        if max(float(np.linalg.norm(move)), float(np.linalg.norm(spin))) <= PALM_THERE:
            return
        rotation = Rotation.from_rotvec(spin).as_matrix() @ now.rotation
        self._reanchor(Transform.unchecked(rotation, now.translation + move))

    def _reanchor(self, palm: Transform) -> None:
        """The palm at ``palm``; every finger's command moved with it."""
        d = palm @ self.t_o_h.inverse()
        r = d.rotation
        for f in self.fingers.values():
            f.base = r @ f.base
            if f.x_cmd is not None:
                f.x_cmd = d.apply(f.x_cmd)
            if f.path is not None:
                start, since, duration = f.path
                f.path = (d.apply(start), since, duration)
            f.grip, f.grip_from = r @ f.grip, r @ f.grip_from
            if f.target is not None:
                f.target = f.target.moved(d)
        self.t_o_h = palm
        self.data.mocap_pos[self._arm] = palm.translation
        x, y, z, w = palm.quaternion_xyzw
        self.data.mocap_quat[self._arm] = (w, x, y, z)

    # -- the controllers ------------------------------------------------------------------------
    def _control(self) -> None:
        dt = float(self.model.opt.timestep)
        touches = self._touches()
        for f in self.fingers.values():
            q = self.data.qpos[f.qpos]
            qd = self.data.qvel[f.dofs]
            bias = self.data.qfrc_bias[f.dofs]
            t = f.target
            touch = touches.get(f.name)
            if f.curling:
                tau = self._curl(f, touch, dt) + bias
            elif t is None or t.posture is not None:
                goal = q if t is None or t.posture is None else t.posture
                assert f.q_cmd is not None
                f.q_cmd = f.q_cmd + np.clip(goal - f.q_cmd, -JOINT_SPEED * dt, JOINT_SPEED * dt)
                tau = JOINT_KP * (f.q_cmd - q) - JOINT_KD * qd + bias
                if t is not None and not f.done.is_set() and np.abs(goal - q).max() < 2e-3:
                    self._finish(f, "converged", "none", 0.0)
            else:
                tau = self._cartesian(f, t, touch, dt) + bias
            self.data.ctrl[f.motors] = np.clip(tau, -self._limits, self._limits)
            if touch is not None:
                f.contact, f.tension = touch[0], touch[1]
            elif f.done.is_set() and f.status in ("converged", "idle"):
                f.contact, f.tension = "none", 0.0

    def _cartesian(
        self, f: _Finger, t: SimTarget, touch: tuple[str, float] | None, dt: float
    ) -> FloatArray:
        mujoco.mj_jacSite(self.model, self.data, self._jac, None, f.site)
        jac = self._jac[:, f.dofs]
        x = self.data.site_xpos[f.site]
        assert f.x_cmd is not None
        assert t.site is not None
        if not f.done.is_set():
            if touch is not None and touch[0] == "proximal" and t.guarded:
                # The reflex: stiffen the proximal joints where they are, curl the distal ones.
                f.curling, f.contact = True, "proximal"
                f.q_cmd = self.data.qpos[f.qpos].copy()
                f.x_cmd = x.copy()
            elif f.following and f.path is not None:
                # The object is carried along: the set-point and the grip go from where they
                # were to the command's together, done when both arrive.
                start, _, _ = f.path
                f.x_cmd = start + self._progress(f) * (t.site - start)
                if self._progress(f) >= 1.0:
                    self._finish(f, "contact" if touch else "converged", _kind(touch), 0.0)
            elif f.waypoint < 2:
                goal = t.via if f.waypoint == 0 and t.via is not None else t.site
                near = f.waypoint == 1 and t.guarded and np.linalg.norm(goal - f.x_cmd) < SLOW
                speed = APPROACH_SPEED if near else CART_SPEED  # no impact: it comes in slowly
                f.x_cmd = _towards(f.x_cmd, goal, speed * dt)
                if float(np.linalg.norm(goal - x)) < (0.003 if f.waypoint == 0 else CONVERGED):
                    f.waypoint += 1
                    if f.waypoint == 2 and not (t.guarded and t.approach is not None):
                        self._finish(f, "converged", "tip" if touch else "none", 0.0)
                if touch is not None and touch[0] == "tip" and f.waypoint >= 1:
                    if t.guarded and t.approach is not None and touch[1] < SEATED:
                        f.waypoint = 2  # touching: creep on until it presses
                    else:
                        self._finish(f, "contact", "tip", touch[1])
            else:  # guarded creep along the approach until the fingertip presses on the object
                if touch is not None and touch[0] == "tip" and touch[1] >= SEATED:
                    self._finish(f, "contact", "tip", touch[1])
                elif f.crept >= MAX_APPROACH:
                    self._finish(f, "no_contact", "none", 0.0)
                else:
                    assert t.approach is not None
                    f.x_cmd = f.x_cmd + APPROACH_SPEED * dt * t.approach
                    f.crept += APPROACH_SPEED * dt
        gap = f.x_cmd - x
        f.error = math.sqrt(float(gap @ gap))  # np.linalg.norm's own sum, without its overhead
        force = t.stiffness @ gap - CART_DAMPING * (jac @ self.data.qvel[f.dofs])
        if touch is not None and touch[0] == "tip":
            f.gripping = True
        posture = self._posture(f, t, jac)
        if f.gripping:  # a flicker of the contact does not drop the grip
            f.grip = t.force
            if f.following and f.path is not None:  # a followed contact's grip, not in a jump
                f.grip = f.grip_from + self._progress(f) * (t.force - f.grip_from)
            force = force + f.grip
        else:
            f.grip = np.zeros(3)
        return np.asarray(jac.T @ force + posture, dtype=float)

    def _posture(self, f: _Finger, t: SimTarget, jac: FloatArray) -> FloatArray:
        """The null-space term: the finger's self-motion turns its last phalange toward the
        commanded direction (as the kinematic proxy's controller does), projected so that it
        leaves the fingertip force alone. Worked out every :data:`POSTURE_EVERY` steps (the
        self-motion is slow), held in between."""
        if t.distal is None:
            return np.zeros(4)
        f.posture_age = (f.posture_age + 1) % POSTURE_EVERY
        if f.posture_age and f.posture_tau is not None:
            return f.posture_tau
        q, qd = self.data.qpos[f.qpos], self.data.qvel[f.dofs]
        c = f.base.T @ t.distal
        phi = float(q[1:].sum())
        cp, sp, c0, s0 = math.cos(phi), math.sin(phi), math.cos(q[0]), math.sin(q[0])
        g0 = -cp * s0 * c[0] + cp * c0 * c[1]
        g1 = -sp * c0 * c[0] - sp * s0 * c[1] + cp * c[2]
        tau = NULL_GAIN * np.array([g0, g1, g1, g1]) - NULL_DAMPING * qd
        gram = jac @ jac.T
        if np.linalg.det(gram) < 1e-18:  # at a singular posture: no self-motion term
            f.posture_tau = np.zeros(4)
        else:
            f.posture_tau = tau - jac.T @ np.linalg.solve(gram, jac @ tau)
        return f.posture_tau

    def _curl(self, f: _Finger, touch: tuple[str, float] | None, dt: float) -> FloatArray:
        """One step of the reflex: the distal joints flex on until the fingertip touches
        (``contact``) or they reach their limits (``blocked``)."""
        q = self.data.qpos[f.qpos]
        assert f.q_cmd is not None
        top = f.curl_limit
        f.q_cmd[2:] = np.minimum(f.q_cmd[2:] + CURL_RATE * dt, top)
        tip = touch is not None and touch[0] == "tip"
        if tip or (np.all(f.q_cmd[2:] >= top) and np.all(q[2:] >= top - 0.02)):
            f.curling = False
            f.x_cmd = self.data.site_xpos[f.site].copy()  # Cartesian control resumes there
            tension = 0.0 if touch is None else touch[1]
            self._finish(f, "contact" if tip else "blocked", "tip" if tip else "proximal", tension)
        return np.asarray(JOINT_KP * (f.q_cmd - q) - JOINT_KD * self.data.qvel[f.dofs], dtype=float)

    def _progress(self, f: _Finger) -> float:
        """How far a follow has gone, 0 to 1, by simulated time."""
        assert f.path is not None
        _, since, duration = f.path
        return min(1.0, (float(self.data.time) - since) / duration)

    def _finish(self, f: _Finger, status: str, contact: str, tension: float) -> None:
        f.status, f.contact, f.tension = status, contact, tension
        f.done.set()

    def _object_contacts(self) -> list[_Touch]:
        """Every contact of a finger link with the object, from MuJoCo's contact list — read
        once per step (the controllers' touches and the state sample share it)."""
        if self._contacts is not None and self._contacts[0] == self.steps:
            return self._contacts[1]
        d = self.data
        out: list[_Touch] = []
        n = int(d.ncon)
        if n:
            con = d.contact
            g1, g2 = con.geom1[:n], con.geom2[:n]
            into = self._is_object[g2]  # the normal runs geom1 → geom2
            rows = np.flatnonzero(self._is_object[g1] | into)
            if rows.size:
                into = into[rows]
                other = np.where(into, g1[rows], g2[rows])
                # The contact frame's force (normal, tangents): elliptic cones keep it as is
                # in the constraint forces (what mj_contactForce returns for them).
                adr, dim = con.efc_address[rows], con.dim[rows]
                take = (adr >= 0)[:, None] & (_AXES[None, :] < np.minimum(dim, 3)[:, None])
                at = np.where(take, adr[:, None] + _AXES[None, :], 0)
                local = np.where(take, d.efc_force[at], 0.0)
                frames = con.frame[rows].reshape(-1, 3, 3)  # rows: normal, tangents
                sign = np.where(into, 1.0, -1.0)[:, None]  # on the object, into it
                normals = sign * frames[:, 0]
                forces = sign * (
                    frames[:, 0] * local[:, :1]
                    + frames[:, 1] * local[:, 1:2]
                    + frames[:, 2] * local[:, 2:]
                )
                points = con.pos[rows]
                for k, g in enumerate(other.tolist()):
                    owner = self._owner.get(g)
                    if owner is None:
                        continue
                    f, link = owner
                    point = points[k]
                    gap = point - d.site_xpos[f.site]
                    tip = link == 3 and math.sqrt(float(gap @ gap)) <= PAD * f.distal + 0.004
                    out.append(
                        _Touch(f.name, link, tip, point, normals[k], forces[k], float(local[k, 0]))
                    )
        self._contacts = (self.steps, out)
        return out

    def _touches(self) -> dict[str, tuple[str, float]]:
        """Per finger, where it touches the object (``tip`` or ``proximal``, a tip touch
        first) and the normal force (N), summed over that kind of touch."""
        out: dict[str, tuple[str, float]] = {}
        for t in self._object_contacts():
            if t.normal_force < TOUCH:
                continue
            where = "tip" if t.tip else "proximal"
            seen = out.get(t.finger)
            if seen is None or (where == "tip" and seen[0] != "tip"):
                out[t.finger] = (where, t.normal_force)
            elif where == seen[0]:
                out[t.finger] = (where, seen[1] + t.normal_force)
        return out

    # -- what the hand senses -------------------------------------------------------------------
    def postures(self) -> dict[str, FloatArray]:
        """Each finger's joints now."""
        with self._lock:
            return {n: self.data.qpos[f.qpos].copy() for n, f in self.fingers.items()}

    def _pose(self, body: int) -> Transform:
        with self._lock:
            xyzw = np.roll(self.data.xquat[body], -1)
            return Transform.from_quaternion(xyzw, self.data.xpos[body].copy())

    def object_pose(self) -> Transform:
        """The object's pose in the world (its frame at the start)."""
        return self._pose(self._object)

    def palm_pose(self) -> Transform:
        """The palm's pose in the world, as simulated (the hand frame)."""
        return self._pose(self._palm)

    def sensed(self) -> dict[str, Any]:
        """Joints, each finger's sensed contact (point, normal, force) — from the contact list
        and from the joint-torque residual — and the object's pose and twist. Worked out once
        per state of the world (its step and its commands): the 500 Hz state publisher gets
        the sample the simulation thread took after its steps, without waiting on the lock."""
        key = (self.steps, self._changes)
        taken = self._sample
        if taken is not None and taken[0] == key:
            return taken[1]
        with self._lock:
            return self._take_sample()

    def _take_sample(self) -> dict[str, Any]:
        """:meth:`sensed` now (under the lock), kept for the state it was taken in."""
        d = self.data
        touches = self._object_contacts()
        contacts = {
            t.finger: {
                "point": t.point.tolist(),
                "normal": t.normal.tolist(),
                "force": t.force.tolist(),
                "link": t.link,
            }
            for t in touches
        }
        # Each finger's tendon-tension estimate: the fingertip force whose Jᵀ-image is what
        # the contacts push back with (least squares, one batch for the hand).
        jacs = np.empty((len(self.fingers), 4, 3))
        residuals = np.empty((len(self.fingers), 4, 1))
        for n, f in enumerate(self.fingers.values()):
            mujoco.mj_jacSite(self.model, d, self._jac, None, f.site)
            jacs[n] = self._jac[:, f.dofs].T
            residuals[n, :, 0] = -d.qfrc_constraint[f.dofs]
        tendons = _least_squares(jacs, residuals)
        palm_p = d.xpos[self._palm].copy()
        palm_r = d.xmat[self._palm].reshape(3, 3)
        tips = (d.site_xpos[[f.site for f in self.fingers.values()]] - palm_p) @ palm_r
        numbers = [d.qpos, d.qvel, d.xpos.ravel(), d.xquat.ravel(), tips.ravel(), tendons.ravel()]
        numbers += [a for t in touches for a in (t.point, t.normal, t.force)]
        if not np.isfinite(np.concatenate(numbers)).all():
            raise SimulationDiverged(f"the simulation diverged at t = {float(d.time):.3f} s")
        fingers = [
            {
                "name": f.name,
                "joints": d.qpos[f.qpos].tolist(),
                "tip": tips[n].tolist(),
                "status": f.status,
                "contact": f.contact,
                "tension": f.tension,
                "error": f.error,
                "touch": contacts.get(f.name),
                "torque_residual_force": tendons[n].tolist(),
            }
            for n, f in enumerate(self.fingers.values())
        ]
        sample = {
            "fingers": fingers,
            "palm_pose": {
                "position": palm_p.tolist(),
                "quaternion_xyzw": d.xquat[self._palm, XYZW].tolist(),
            },
            "object_pose": {
                "position": d.xpos[self._object].tolist(),
                "quaternion_xyzw": d.xquat[self._object, XYZW].tolist(),
            },
            "object_twist": d.qvel[:6].tolist(),  # the free joint's: linear (world), angular (body)
            "released": self.released,
            "sim_time": float(d.time),
        }
        self._sample = ((self.steps, self._changes), sample)
        return sample


def _least_squares(a: FloatArray, b: FloatArray) -> FloatArray:
    """``argmin_x |a x − b|`` for a batch of ``a`` ``(n, 4, 3)``, ``b`` ``(n, 4, 1)``: the normal
    equations where every ``aᵀa`` is well conditioned (a batched 3×3 solve, several times
    cheaper than an SVD), the pseudo-inverse where one is near singular."""
    at = np.swapaxes(a, 1, 2)
    gram = at @ a
    scale = np.trace(gram, axis1=1, axis2=2) / 3.0
    if np.all(np.linalg.det(gram) > 1e-9 * scale**3):
        return np.asarray(np.linalg.solve(gram, at @ b)[..., 0], dtype=float)
    return np.asarray((np.linalg.pinv(a) @ b)[..., 0], dtype=float)


def _kind(touch: tuple[str, float] | None) -> str:
    return "none" if touch is None else touch[0]


def _step(
    v: FloatArray, gap: FloatArray, top: float, accel: float, dt: float
) -> tuple[FloatArray, FloatArray, bool]:
    """One step toward ``gap`` (a translation or a rotation vector): the motion, the velocity
    after it — toward the gap at the speed it can still brake from in that distance (at most
    ``top``), changed by at most ``accel·dt`` — and whether it arrives (then the rest of the
    gap, at rest)."""
    dist = float(np.linalg.norm(gap))
    want = np.zeros(3) if dist == 0.0 else gap * (min(top, math.sqrt(2 * accel * dist)) / dist)
    change = want - v
    size = float(np.linalg.norm(change))
    limit = accel * dt
    v = want if size <= limit else v + change * (limit / size)
    if float(np.linalg.norm(v)) * dt >= dist - PALM_THERE:
        return gap, np.zeros(3), True
    return v * dt, v, False


def _towards(x: FloatArray, goal: FloatArray, step: float) -> FloatArray:
    gap = goal - x
    dist = float(np.linalg.norm(gap))
    return goal.copy() if dist <= step else x + gap * (step / dist)
