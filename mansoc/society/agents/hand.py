"""The Hand Prerogative: virtual displacements of the hand frame.

The policy around it: docs/society.md, the Conditioning agent.

Each request tries the twelve virtual displacements (± a step along and about each axis) and
takes the best one that improves the current score while every finger still reaches its
contact on the virtual object. The score depends on the phase the Conditioning agent gives:

- ``prepare`` (the Object Prerogative has not converged): maximise the sum of the fingers'
  weighted indices — the manipulability gradient toward well-conditioned postures;
- ``comply`` (it has): minimise the task error of the contact system as the fingers can apply
  it (:func:`mansoc.domain.conditioning.compliance_errors`) — the hand complies to the task.

When no displacement improves, the steps are halved down to a floor before the prerogative
reports a stall. The agent owns ``hand_frame`` and ``hand_score``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from mansoc.domain import decisions
from mansoc.domain.conditioning import DISPLACEMENT_LABELS, displacement_arrays
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem
from mansoc.society.agent import Agent
from mansoc.society.agents.context import (
    ConditioningMemo,
    ConditioningModels,
    FrameReaches,
    frame_compliance_errors,
    reach_frame_arrays,
    reach_frames,
)
from mansoc.society.blackboard import Blackboard
from mansoc.society.scheduler import Scheduler
from mansoc.society.state import CONTACTS, HAND_FRAME, HAND_SCORE, HandFrameState, HandScoreState

__all__ = ["HandPrerogative", "HandRequest", "HandResult"]

Phase = Literal["prepare", "comply"]
_Move = tuple[float, str, Transform, FrameReaches, int]  # score, label, frame, reaches, row


def _best_above(scores: list[float | None], floor: float) -> tuple[int, float] | None:
    """The first of the highest scores that improve on ``floor`` beyond the tolerance of
    :mod:`mansoc.domain.decisions`, with its position (the displacements' fixed order breaks
    ties)."""
    k = decisions.best_improving(scores, floor, maximize=True)
    if k is None:
        return None
    s = scores[k]
    assert s is not None
    return k, s


@dataclass(frozen=True)
class HandRequest:
    iteration: int
    phase: Phase


@dataclass(frozen=True)
class HandResult:
    improved: bool
    score: float
    displacement: str


class HandPrerogative(Agent[HandRequest, HandResult]):
    """Drives the hand frame to positions and orientations that best address the task."""

    name = "hand"
    priority = 1
    pattern_multiples = (2, 4, 8, 16)
    reads = frozenset({"contacts", "hand_frame"})
    writes = frozenset({"hand_frame", "hand_score"})

    def __init__(
        self,
        board: Blackboard,
        scheduler: Scheduler,
        models: ConditioningModels,
        memo: ConditioningMemo | None = None,
        **kwargs: object,
    ) -> None:
        super().__init__(board, scheduler, resources=("hand_frame",), **kwargs)  # type: ignore[arg-type]
        if models.hand_frame is None:
            raise ValueError("the Hand Prerogative needs a hand frame")
        self.models = models
        self.memo = memo if memo is not None else ConditioningMemo()
        self.frame: Transform = models.hand_frame
        self.translation_step = models.hand_step
        self.rotation_step = models.hand_rotation_step
        self._current: tuple[tuple[object, ...], float] | None = None
        self._write_frame(0, "start")

    def _write_frame(self, iteration: int, displacement: str) -> None:
        state = HandFrameState(
            iteration=iteration,
            position=self.frame.translation.tolist(),
            quaternion_xyzw=self.frame.quaternion_xyzw.tolist(),
            displacement=displacement,
        )
        # Readers work with this transform, not its quaternion round trip (as the actuation
        # agents do).
        self.memo.frame_written(state, self.frame)
        self.bb.write(HAND_FRAME, state)

    def _contacts(self) -> ContactSystem:
        return self.memo.contacts_from(self.models, self.bb.read(CONTACTS))

    def score(self, frame: Transform, cs: ContactSystem, phase: Phase) -> float | None:
        """Higher is better; ``None`` when a finger cannot reach its contact."""
        return self._scores(reach_frames(self.models, [frame], cs), cs, phase)[0]

    def _scores(self, batch: FrameReaches, cs: ContactSystem, phase: Phase) -> list[float | None]:
        """Each frame's score (all compliance errors in one batch); ``None``: a finger misses,
        or the arm cannot reach the frame."""
        ok = batch.reachable(self.models.arm)
        if phase == "prepare":
            return [float(x) if good else None for x, good in zip(batch.index_sum, ok, strict=True)]
        out: list[float | None] = [None] * len(batch)
        live = np.flatnonzero(ok)
        if live.size == 0:
            return out
        errors = frame_compliance_errors(self.models, batch, cs, live)
        for k, e in zip(live, errors, strict=True):
            out[k] = -float(e)
        return out

    async def handle(self, request: HandRequest) -> HandResult:
        cs = self._contacts()
        key = (request.phase, cs.sites.tobytes())  # a mesh's (u, v) are 0: not the key
        # The current frame's score, unless the last move left it: then it is scored in the
        # first batch, ahead of the displacements (one pass over the fingers, not two).
        known = self._current is not None and self._current[0] == key
        current: float | None = self._current[1] if self._current is not None and known else None
        base = float("-inf") if current is None else current
        while True:
            best: _Move | None = None
            rotations, origins = displacement_arrays(
                self.frame, self.translation_step, self.rotation_step
            )
            ahead = 0 if known else 1
            if ahead:
                rotations = np.concatenate([self.frame.rotation[None], rotations])
                origins = np.concatenate([self.frame.translation[None], origins])
            await self.scheduler.checkpoint("conditioning")
            batch = reach_frame_arrays(self.models, rotations, origins, cs)
            all_scores = self._scores(batch, cs, request.phase)
            if ahead:
                current = all_scores[0]
                base = float("-inf") if current is None else current
                known = True
            scores = all_scores[ahead:]
            top = _best_above(scores, base)
            if top is not None:
                k = top[0] + ahead
                best = (top[1], DISPLACEMENT_LABELS[top[0]], batch.frame(k), batch, k)
            await self.scheduler.checkpoint("conditioning")
            if best is not None and self.models.hand_pattern_moves:
                best = self._pattern(best, list(DISPLACEMENT_LABELS), scores, cs, request.phase)
            if best is not None:
                self.frame = best[2]
                # The Finger Prerogative asks next about the frame taken.
                self.memo.remember(best[2], cs, best[3].of(best[4]))
                self._current = (key, best[0])
                self._write_frame(request.iteration, best[1])
                self._write_score(request, best[0], stalled=False)
                return HandResult(True, best[0], best[1])
            if self.translation_step / 2 < self.models.min_hand_step:
                self._write_score(request, base, stalled=True)
                return HandResult(False, base, "none")
            self.translation_step /= 2
            self.rotation_step /= 2

    def _pattern(
        self,
        best: _Move,
        labels: list[str],
        scores: list[float | None],
        cs: ContactSystem,
        phase: Phase,
    ) -> _Move:
        """Pattern moves after the best virtual displacement: further along it, and along the
        gradient the twelve scores give (central differences in step units), at the
        :attr:`pattern_multiples` of a step — all scored in one batch; the best that improves
        on ``best`` is taken. A win beyond one step lets the steps grow back."""
        steps = np.array([self.translation_step] * 3 + [self.rotation_step] * 3)
        axis = labels.index(best[1])
        along = np.zeros(6)
        along[axis // 2] = (1.0 if axis % 2 == 0 else -1.0) * steps[axis // 2]
        tries: list[tuple[str, np.ndarray]] = [
            (f"{best[1]} x{k}", along * k) for k in self.pattern_multiples
        ]
        if all(x is not None for x in scores):
            ss = np.array(scores, dtype=float).reshape(6, 2)
            grad = (ss[:, 0] - ss[:, 1]) / 2.0
            norm = float(np.linalg.norm(grad))
            if norm > 0:
                direction = grad / norm * steps
                tries += [(f"gradient x{k}", direction * k) for k in (1, *self.pattern_multiples)]
        frames = [self.frame.displaced(twist) for _, twist in tries]
        batch = reach_frames(self.models, frames, cs)
        top = _best_above(self._scores(batch, cs, phase), best[0])
        if top is not None:
            k, s = top
            best = (s, tries[k][0], frames[k], batch, k)
        if best[1] not in labels and not best[1].endswith(" x1"):
            self.translation_step = min(2 * self.translation_step, self.models.hand_step)
            self.rotation_step = min(2 * self.rotation_step, self.models.hand_rotation_step)
        return best

    def _write_score(self, request: HandRequest, score: float, *, stalled: bool) -> None:
        self.bb.write(
            HAND_SCORE,
            HandScoreState(
                iteration=request.iteration,
                phase=request.phase,
                score=score if score != float("-inf") else -1e300,
                translation_step=self.translation_step,
                rotation_step=self.rotation_step,
                stalled=stalled,
            ),
        )

    def reset_steps(self) -> None:
        """Back to the configured steps (a new phase starts with coarse moves)."""
        self.translation_step = self.models.hand_step
        self.rotation_step = self.models.hand_rotation_step
