"""Reconditioning under actuation: partition the contacts, replace a finger (the paper's §3).

When the envelope watch recognises Conditioning, this agent (holding the ``conditioning``
attention) takes the finger that left the envelope, finds a subset of the other contacts that
alone passes the robustness test and holds the load (:func:`mansoc.domain.partition`), lets that
subset hold while the finger lifts, searches the surface for the site where the finger is best
conditioned and the whole contact set still meets the task and holds the load, places the
finger there, and hands the attention back to Actuation. If no subset can hold, the object is not
released: :class:`RegraspImpossible` ends the run, which aborts safely and says why.
"""

from __future__ import annotations

import asyncio
import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mansoc.domain import decisions
from mansoc.domain.approach import ReplacementPath, replacement_path
from mansoc.domain.equilibrium import scaled_wrench
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.hand import FingerReach
from mansoc.domain.mesh import MeshContactSystem
from mansoc.domain.partition import Hold, holding_subsets
from mansoc.errors import MansocError
from mansoc.society.agent import AgentBase, AgentState, StatusSink
from mansoc.society.agents.actuation import contact_forces, gravity_at
from mansoc.society.agents.context import (
    ConditioningMemo,
    ConditioningModels,
    contacts_state,
    finger_state,
)
from mansoc.society.agents.sensing import Sensing
from mansoc.society.agents.sites import ranked_sites, replaceable_after, site_reaches
from mansoc.society.agents.tracking import fingertip_goals
from mansoc.society.blackboard import Blackboard
from mansoc.society.envelope import EnvelopeWatch
from mansoc.society.ports import HandPort, HandRefused
from mansoc.society.scheduler import Scheduler
from mansoc.society.state import (
    ACTUATION,
    CONTACTS,
    FINGERS,
    HAND_FRAME,
    REGRASP,
    ActuationState,
    ContactForce,
    ContactsState,
    FingersState,
    FingerState,
    RegraspState,
)

__all__ = ["LiftTrial", "RegraspAgent", "RegraspImpossible", "Replacement", "TrialFailed"]

_CANDIDATES = 24  # feasible sites weighed per replacement (making way: that free), best first
_MAKE_WAY_TRIES = 3  # fingers moved at most to make way for one that cannot be lifted


def _worst_first(names: list[str], by_name: dict[str, FingerState]) -> list[str]:
    """``names`` ordered by weighted index, worst first; ties keep the given order."""

    def index(name: str) -> float:
        return by_name[name].index if name in by_name else 0.0

    def order(a: str, b: str) -> int:
        return decisions.compare(index(a), index(b))

    return sorted(names, key=functools.cmp_to_key(order))


class RegraspImpossible(MansocError):
    """No subset of the contacts can hold the object while a finger is replaced."""


class NothingHolds(RegraspImpossible):
    """This finger cannot be lifted now: no subset of the other contacts holds without it."""


class TrialFailed(NothingHolds):
    """The held subset was tried on the hand and did not hold: the finger was put back."""


@dataclass(frozen=True)
class LiftTrial:
    """How a held subset is tried before a finger is lifted off a sensed object (seconds, m):
    the finger lets go in place for ``settle``, backs off ``hover`` (or takes the first leg of
    its path off the object), and the object is watched until ``watch`` after; moving more than
    ``max_slip`` from where it settled, the finger is put back."""

    settle: float = 0.25
    hover: float = 0.003
    watch: float = 0.3
    max_slip: float = 0.002
    poll: float = 0.01


@dataclass(frozen=True)
class Replacement:
    finger: str
    contact: str
    cause: str
    held: tuple[str, ...]
    from_uv: tuple[float, float]
    to_uv: tuple[float, float]
    index_before: float
    index_after: float
    angle_deg: float

    def to_json(self) -> dict[str, object]:
        return {
            "finger": self.finger,
            "contact": self.contact,
            "cause": self.cause,
            "held": list(self.held),
            "from_uv": list(self.from_uv),
            "to_uv": list(self.to_uv),
            "index_before": self.index_before,
            "index_after": self.index_after,
            "angle_deg": self.angle_deg,
        }


class RegraspAgent(AgentBase):
    """The Conditioning agent's work while Actuation is interrupted."""

    name = "regrasp"
    priority = 3
    reads = frozenset({"contacts", "hand_frame", "fingers", "actuation"})
    writes = frozenset({"contacts", "fingers", "regrasp"})
    attention = ("conditioning",)

    def __init__(
        self,
        board: Blackboard,
        scheduler: Scheduler,
        models: ConditioningModels,
        watch: EnvelopeWatch,
        mass: float,
        gravity: np.ndarray,
        min_grip: float,
        max_regrasps: int,
        status_sink: StatusSink | None = None,
        memo: ConditioningMemo | None = None,
        cone_margin: float = 0.0,
        held_grip: float | None = None,
        held_tilt_deg: float = 0.0,
    ) -> None:
        super().__init__(board, scheduler, resources=("fingers",), status_sink=status_sink)
        self.models = models
        self.memo = memo if memo is not None else ConditioningMemo()
        self.watch = watch
        self.mass = mass
        self.gravity = gravity
        self.min_grip = min_grip
        self.max_regrasps = max_regrasps
        self.cone_margin = cone_margin  # fraction of μ the held subsets' grips keep inside
        self.held_tilt_deg = held_tilt_deg  # a held subset also holds the load tilted so far
        self.held_grip = min_grip if held_grip is None else held_grip  # N, a held contact's least
        self.replacements: list[Replacement] = []
        self.port: HandPort | None = None  # with hardware: the hand lifts and places the finger
        self.trial: LiftTrial | None = None  # with a hand that senses the object: try first
        self.log: Callable[[str], None] | None = None  # told of a trial that failed
        self.sensing: Sensing | None = None  # with hardware: the plan goes on from what it sensed
        # With hardware: the whole grasp's grips for the board's contacts (the Equilibrium
        # Prerogative's), sent once a replaced finger is down (then the fingers settle) or a
        # tried one is put back.
        self.whole_grips: Callable[[], Mapping[str, Sequence[float]]] | None = None
        self.regrip_s = 0.3  # s
        self._armed = asyncio.Event()

    def arm(self) -> None:
        """Actuation is about to start: from now on the conditioning attention is this agent's."""
        self._armed.set()

    async def run(self) -> None:
        await self._armed.wait()
        while True:
            await self.scheduler.attention("conditioning")
            self.set_state(AgentState.WORKING)
            try:
                try:
                    cause = await self.replace_one()
                except HandRefused as exc:  # nothing of it was done: stop, sending nothing more
                    raise RegraspImpossible(f"{exc}: stopped, nothing more sent") from exc
            except RegraspImpossible as exc:
                self.set_state(AgentState.FAILED, str(exc))
                raise
            self.steps = len(self.replacements)
            self.set_state(AgentState.IDLE)
            self.scheduler.grant("actuation", cause)

    def _external(self) -> tuple[np.ndarray, float]:
        act: ActuationState | None = self.bb.read(ACTUATION)
        angle = math.radians(act.angle_deg) if act is not None else 0.0
        weight = self.mass * gravity_at(self.gravity, angle)
        return scaled_wrench(weight, np.zeros(3), self.models.obj.torque_scale), (
            act.angle_deg if act is not None else 0.0
        )

    async def replace_one(self) -> str:
        m = self.models
        hand = m.hand
        assert hand is not None
        if len(self.replacements) >= self.max_regrasps:
            raise RegraspImpossible(f"more than {self.max_regrasps} finger replacements needed")
        violators = [v for v in self.watch.violations if v.finger is not None]
        fingers: FingersState = self.bb.need(FINGERS)
        by_name = {f.name: f for f in fingers.fingers}
        if violators:
            # The worst-conditioned violator; ties go to the first in the hand's finger order.
            violating = {v.finger for v in violators if v.finger}
            names = [f.name for f in fingers.fingers if f.name in violating]
            names += sorted(violating - set(names))
            finger = _worst_first(names, by_name)[0]
            cause = "; ".join(v.describe() for v in violators if v.finger == finger)
            try:
                return await self._replace(finger, cause, fingers, by_name)
            except NothingHolds as exc:
                return await self._make_way(finger, cause, exc)
        if any(v.what.startswith("partition") for v in self.watch.violations):
            # Keep the set partitionable: move the finger that restores it, worst-placed first.
            blocked = {
                v.what.split("(")[1].split(" ")[0]
                for v in self.watch.violations
                if v.what.startswith("partition")
            }
            contacts = self.bb.need(CONTACTS)
            movable = [c.finger for c in contacts.contacts if c.finger and c.name not in blocked]
            cause = "; ".join(v.describe() for v in self.watch.violations)
            need = len(contacts.contacts) - len(blocked) + 1  # replaceable after the move
            for finger in _worst_first(movable, by_name):
                try:
                    return await self._replace(
                        finger, cause, fingers, by_name, min_replaceable=need
                    )
                except RegraspImpossible:
                    continue
            raise RegraspImpossible(
                f"no finger replacement keeps the grasp partitionable ({cause})"
            )
        what = "; ".join(v.describe() for v in self.watch.violations) or "unknown"
        if self.watch.violations and all(
            v.what.startswith("sensed") for v in self.watch.violations
        ):
            raise RegraspImpossible(
                f"the grasp is failing as sensed ({what}): stopped with every finger on the"
                " object, none lifted"
            )
        raise RegraspImpossible(f"the envelope was left with no finger to replace ({what})")

    async def _make_way(self, finger: str, cause: str, stuck: RegraspImpossible) -> str:
        """``finger`` cannot be lifted now: first move another finger to a site after which a
        subset without ``finger`` holds, then replace ``finger``. With a hand that senses, the
        finger moved lands a little off its planned site; if ``finger`` still cannot be
        lifted from where it did land, another finger makes way (at most
        :data:`_MAKE_WAY_TRIES` moves)."""
        for _ in range(_MAKE_WAY_TRIES):
            contacts = self.bb.need(CONTACTS)
            i = next(j for j, c in enumerate(contacts.contacts) if c.finger == finger)
            fingers: FingersState = self.bb.need(FINGERS)
            by_name = {f.name: f for f in fingers.fingers}
            others = [c.finger for c in contacts.contacts if c.finger and c.finger != finger]
            for other in _worst_first(others, by_name):
                try:
                    await self._replace(
                        other, f"making way for {finger} ({cause})", fingers, by_name, frees=i
                    )
                    break
                except RegraspImpossible:
                    continue
            else:
                raise stuck
            fingers = self.bb.need(FINGERS)
            try:
                return await self._replace(
                    finger, cause, fingers, {f.name: f for f in fingers.fingers}
                )
            except NothingHolds as exc:
                stuck = exc
        raise stuck

    async def _replace(
        self,
        finger: str,
        cause: str,
        fingers: FingersState,
        by_name: dict[str, FingerState],
        *,
        min_replaceable: int = 0,
        frees: int | None = None,
    ) -> str:
        m = self.models
        assert m.hand is not None
        contacts = self.bb.need(CONTACTS)
        cs = self.memo.contacts_from(m, contacts)
        i = next(j for j, c in enumerate(contacts.contacts) if c.finger == finger)
        external, angle = self._external()
        hold, held, held_forces = await asyncio.to_thread(
            self._holding, cs, i, finger, contacts, external
        )
        number = len(self.replacements) + 1
        before = by_name[finger].index if finger in by_name else 0.0
        from_uv = (float(cs.u[i]), float(cs.v[i]))

        def record(**change: object) -> RegraspState:
            return RegraspState(
                number=number,
                phase="lift",
                finger=finger,
                contact=contacts.contacts[i].name,
                cause=cause,
                held=list(held),
                held_error=hold.error,
                held_max_intensity=hold.equilibrium.max_intensity,
                held_forces=held_forces,
                from_uv=list(from_uv),
                to_uv=None,
                index_before=before,
                index_after=None,
            ).model_copy(update=change)

        # Where it will go is planned before anything is lifted: a finger is only let go once
        # there is a site to put it back.
        frame = self.memo.frame_of(self.bb.need(HAND_FRAME))
        if isinstance(cs, MeshContactSystem):  # the sites are a ring in u: a mesh has no u
            raise RegraspImpossible(
                f"{finger} would be replaced, and a mesh's regrasp sites are not built yet"
            )
        best = await self._best_site(
            cs, i, finger, frame, external, min_replaceable=min_replaceable, frees=frees
        )
        if best is None:
            raise RegraspImpossible(f"no site on the surface where {finger} can be placed again")
        self.bb.write(REGRASP, record(phase="lift", to_uv=None, index_after=None))
        await self.scheduler.checkpoint("conditioning")
        u_new, v_new, reach, _, path = best
        if self.port is not None:
            # The held subset takes the load before the finger lets go.
            grips = {c.name: c.force for c in held_forces}
            resting = None if self.sensing is None else self.sensing.object_position()
            await self.port.track(fingertip_goals(m.hand.model, fingers, frame, grips))
            try:
                tried = await self._try_held(
                    finger,
                    fingers,
                    frame,
                    grips,
                    cs.frame.n[i],
                    held,
                    angle,
                    path.postures[:1],
                    resting,
                )
            except TrialFailed as exc:
                self.bb.write(REGRASP, record(phase="caught", cause=f"{cause}; {exc}"))
                raise
            rest = path.postures[1:] if tried else path.postures
            if rest or not tried:
                await self.port.lift(finger, rest)
            self._still_held(finger)
        await self._place(finger, cs, i, (u_new, v_new), reach, frame, contacts, fingers, path)
        self._still_held(finger)
        if self.sensing is not None:  # the plan goes on from where the finger did land
            self.sensing.rebase(angle)
            await self._regrip(angle)
        placed = self.bb.need(CONTACTS).contacts[i]
        u_new, v_new = placed.u, placed.v
        index_after = next(f.index for f in self.bb.need(FINGERS).fingers if f.name == finger)
        self.bb.write(
            REGRASP,
            record(phase="place", to_uv=[float(u_new), float(v_new)], index_after=index_after),
        )
        self.replacements.append(
            Replacement(
                finger,
                contacts.contacts[i].name,
                cause,
                held,
                from_uv,
                (float(u_new), float(v_new)),
                before,
                index_after,
                angle,
            )
        )
        return (
            f"reconditioned: {finger} replaced at u {math.degrees(u_new):.1f}°, "
            f"index {before:.2e} → {index_after:.2e}, held by {', '.join(held)}"
        )

    async def _try_held(
        self,
        finger: str,
        fingers: FingersState,
        frame: Transform,
        grips: dict[str, list[float]],
        normal: np.ndarray,
        held: tuple[str, ...],
        angle: float,
        retreat: tuple[np.ndarray, ...],
        resting: np.ndarray | None = None,
    ) -> bool:
        """The held subset tried on the hand (:class:`LiftTrial`): a subset the planner's
        quasi-static model passes may still let the object roll off its compliant fingertips.
        The finger has let go in place, the object watched from where it was before
        (``resting``, else now) through the settle (up to twice ``max_slip``: the load shifts);
        then it backs off ``hover`` along the normal (or, where the finger cannot reach that
        point, takes the first, planned leg of its path, ``retreat``) while the object is
        watched, and ``watch`` more. If the object
        moves, the finger comes straight back (as far in again as the object went) and the
        whole grasp grips again, the plan is rebased on what the hand senses, and
        :class:`TrialFailed` is raised: another finger may make way, or the run stops with every
        finger on the object. Whether the finger took ``retreat`` (the rest of its path is to
        follow)."""
        trial, port, sensing, hand = self.trial, self.port, self.sensing, self.models.hand
        if trial is None or port is None or sensing is None or hand is None:
            return False
        start = sensing.object_position() if resting is None else resting
        if start is None:
            return False  # a hand that does not sense the object: nothing to watch

        async def moved_from(where: np.ndarray) -> float:
            """How far the object is, one poll on, from ``where`` (m)."""
            await asyncio.sleep(trial.poll)
            now = sensing.object_position()
            return 0.0 if now is None else float(np.linalg.norm(now - where))

        # The settle is watched too: a subset that lets the object run away (a grasp unstable
        # on compliant fingertips runs off exponentially) is caught as soon as the finger has
        # let go, before it backs off and while it is still at the object. The load shifting
        # to the subset moves the object by itself — a few newtons on fingertips of 1000 N/m,
        # up to ~2.5 mm on the simulated hand — so the settle allows twice the trial's slip.
        inward = np.asarray(normal, dtype=float)
        moved = waited = 0.0
        while waited < trial.settle and moved <= 2 * trial.max_slip:
            moved = await moved_from(start)
            waited += trial.poll
        settled = sensing.object_position()
        if settled is None:
            return False
        if moved <= 2 * trial.max_slip:
            goals = fingertip_goals(hand.model, fingers, frame, grips)
            tip = next(np.asarray(f.tip, dtype=float) for f in fingers.fingers if f.name == finger)
            off = tip - trial.hover * inward
            hovers = hand.reach(finger, frame, off, self.models.virtual).reachable
            if hovers:
                out = frame.inverse().apply_vector(-inward) * trial.hover
                backing = asyncio.ensure_future(
                    port.track([(n, p + out if n == finger else p, d, f) for n, p, d, f in goals])
                )
            elif retreat:
                backing = asyncio.ensure_future(port.lift(finger, retreat))
            else:
                return False
            # Watched from the moment the finger starts to back off until ``watch`` after it is
            # off: an object that goes as the finger leaves is caught at once. (The hand takes
            # its commands in order: the finger comes back once it is off.)
            waited = 0.0
            try:
                while not backing.done() or waited < trial.watch:
                    moved = await moved_from(settled)
                    if backing.done():
                        waited += trial.poll
                    if moved > trial.max_slip:
                        break
                else:
                    return not hovers  # hovering, the lift takes its whole path from there
            finally:
                await backing
        # Back, as far in again as the object went (at most twice the trial's slip), with the
        # whole grasp's grip (the held subset's where none holds the load).
        whole = (self.whole_grips() if self.whole_grips is not None else {}) or grips
        deeper = frame.inverse().apply_vector(inward) * min(moved, 2 * trial.max_slip)
        await port.track(
            [
                (n, p + deeper if n == finger else p, d, f)
                for n, p, d, f in fingertip_goals(hand.model, fingers, frame, whole)
            ]
        )
        sensing.rebase(angle)
        what = (
            f"{', '.join(held)} did not hold the object when {finger} let go: it moved"
            f" {1e3 * moved:.1f} mm (more than {1e3 * trial.max_slip:g} mm); {finger} was put"
            " back"
        )
        if self.log is not None:
            self.log("sensed: " + what)
        raise TrialFailed(what)

    def _still_held(self, finger: str) -> None:
        """Stop if the hand sensed the object slipping while ``finger`` was off."""
        if self.watch.slipping is not None:
            raise RegraspImpossible(
                f"the object slipped while {finger} was being replaced ({self.watch.slipping})"
            )

    async def _regrip(self, angle: float) -> None:
        """A replaced finger is down: the whole grasp grips again as planned at the sites the
        plan was rebased on, the fingers settle under the grips for :attr:`regrip_s`, and the
        plan is rebased again on where they settled — before the turn goes on or another
        finger lets go. A finger placed pressing at 0.3 N often lands on its pad and rolls on
        it as its grip comes up (a millimetre or two on the simulated hand): rebased only when
        it landed, its set-point would stay where it landed and its spring would push against
        its own grip from then on."""
        if self.port is None or self.sensing is None or self.whole_grips is None:
            return
        hand = self.models.hand
        assert hand is not None
        fingers: FingersState = self.bb.need(FINGERS)
        frame = self.memo.frame_of(self.bb.need(HAND_FRAME))
        await self.port.track(fingertip_goals(hand.model, fingers, frame, self.whole_grips()))
        await asyncio.sleep(self.regrip_s)
        self.sensing.rebase(angle)

    def _holding(
        self,
        cs: ContactSystem,
        i: int,
        finger: str,
        contacts: ContactsState,
        external: np.ndarray,
    ) -> tuple[Hold, tuple[str, ...], list[ContactForce]]:
        """The subset that holds while contact ``i`` is lifted (the largest, then the least
        intense), its contacts' names and its grip forces; NothingHolds if none does."""
        m = self.models
        holds = holding_subsets(
            cs,
            m.task,
            external,
            min_normal=self.held_grip,
            tolerance=m.tolerance,
            without=[i],
            cone_margin=self.cone_margin,
            tilt_deg=self.held_tilt_deg,
        )
        if not holds:
            raise NothingHolds(
                f"no subset of the other contacts can hold the object while {finger} is lifted"
            )
        largest = [h for h in holds if len(h.contacts) == len(holds[0].contacts)]
        hold = largest[decisions.best_index([h.equilibrium.max_intensity for h in largest]) or 0]
        held = tuple(contacts.contacts[j].name for j in hold.contacts)
        held_forces = contact_forces(
            held,
            hold.equilibrium,
            cs.frame.n[list(hold.contacts)],
            m.obj.contact_model.friction,
        )
        return hold, held, held_forces

    async def _place(
        self,
        finger: str,
        cs: ContactSystem,
        i: int,
        site: tuple[float, float],
        reach: FingerReach,
        frame: Transform,
        contacts: ContactsState,
        fingers: FingersState,
        path: ReplacementPath,
    ) -> None:
        """Put ``finger`` down at ``site``: the contacts and the fingers' states written, and
        with a hand port, the finger placed by a guarded move from the end of ``path`` and its
        fingertip contact sensed."""
        m = self.models
        hand = m.hand
        assert hand is not None
        u_all, v_all = cs.u.copy(), cs.v.copy()
        u_all[i], v_all[i] = site
        self.bb.write(CONTACTS, contacts_state(m, cs.moved(u_all, v_all), contacts.iteration))
        if self.port is not None:
            spec = hand.model.finger(finger)
            f_new = m.obj.surface.frame(*site)
            placed = await self.port.place(
                finger,
                spec.mount.apply(spec.model.fk(reach.joints)),
                spec.mount.apply_vector(spec.model.distal_direction(reach.joints)),
                frame.inverse().apply_vector(f_new.n),
                path.standoff,
            )
            contact = str(placed.get("contact", "none"))
            if contact != "tip":
                raise RegraspImpossible(
                    f"{finger} was placed but sensed no tip contact ({contact})"
                )
        new_state = finger_state(
            hand, finger, contacts.contacts[i].name, reach.joints, reach.index, frame
        )
        self.bb.write(
            FINGERS,
            FingersState(
                iteration=fingers.iteration,
                fingers=[new_state if f.name == finger else f for f in fingers.fingers],
            ),
        )

    async def _best_site(
        self,
        cs: ContactSystem,
        i: int,
        finger: str,
        frame: Transform,
        external: np.ndarray,
        *,
        min_replaceable: int = 0,
        frees: int | None = None,
    ) -> tuple[float, float, FingerReach, int, ReplacementPath] | None:
        """Where to put the finger back: among the reachable sites inside the envelope where
        the whole set meets the task and holds (and, with ``frees``, after which some subset
        without that contact holds) and that the finger can get to round the object, the one
        after which most contacts stay replaceable, then with the most travel left in the
        direction of the turn, then the best conditioned."""
        m = self.models
        assert m.hand is not None
        # The search runs off the event loop, so the hand's state keeps flowing (and its
        # heartbeat with it) however long it takes; it is pure, so the answer is the same.
        reaches = await asyncio.to_thread(site_reaches, m, cs, i, finger, frame)
        await self.scheduler.checkpoint("conditioning")
        candidates = ranked_sites(
            m, finger, reaches, self.watch.config, self._direction(), float(cs.v[i])
        )
        fingers: FingersState = self.bb.need(FINGERS)
        now = next((f.joints for f in fingers.fingers if f.name == finger), None)
        best: tuple[int, int, float, float, float, FingerReach, ReplacementPath] | None = None
        feasible = 0
        hand = m.hand

        def weigh(u: float, v: float, r: FingerReach) -> tuple[list[int], ReplacementPath] | None:
            u_all, v_all = cs.u.copy(), cs.v.copy()
            u_all[i], v_all[i] = u, v
            replaceable = replaceable_after(
                m,
                cs.moved(u_all, v_all),
                external,
                self.min_grip,
                self.cone_margin,
                self.held_grip,
                self.held_tilt_deg,
            )
            if replaceable is None:
                return None
            path = replacement_path(
                hand,
                finger,
                frame,
                now,
                cs.frame.n[i],
                r.joints,
                m.obj.surface.frame(u, v).n,
                m.obj.surface,
                clearance=m.clearance,
            )
            return None if path is None else (replaceable, path)

        for steps, index, u, v, r in candidates:
            if feasible >= _CANDIDATES:
                break
            weighed = await asyncio.to_thread(weigh, u, v, r)
            await self.scheduler.checkpoint("conditioning")
            if weighed is None:
                continue
            replaceable, path = weighed
            if frees is not None and frees not in replaceable:
                continue  # not a site that makes way: the search goes on past it
            feasible += 1
            count = len(replaceable)
            if (
                best is None
                or (count, steps) > best[:2]
                or (
                    (count, steps) == best[:2] and decisions.improves(index, best[2], maximize=True)
                )
            ):
                best = (count, steps, index, u, v, r, path)
        if best is None or best[0] < min_replaceable:
            return None
        return best[3], best[4], best[5], best[0], best[6]

    def _direction(self) -> int:
        """+1 or −1: the way sites travel through a finger's workspace as the object turns."""
        act: ActuationState | None = self.bb.read(ACTUATION)
        if act is None or act.motion != "rotate" or act.target_deg == 0:
            return 0
        return 1 if act.target_deg > 0 else -1
