"""The Hand Prerogative: virtual displacements of the hand frame (DESIGN.md §3.6).

Each request tries the twelve virtual displacements (± a step along and about each axis) and
takes the best one that improves the current score while every finger still reaches its
contact on the virtual object. The score depends on the phase the Conditioning agent gives:

- ``prepare`` (the Object Prerogative has not converged): maximise the sum of the fingers'
  weighted indices — the manipulability gradient toward well-conditioned postures;
- ``comply`` (it has): minimise the task error of the contact system as the fingers can apply
  it (:func:`mansoc.domain.conditioning.compliance_error`) — the hand complies to the task.

When no displacement improves, the steps are halved down to a floor before the prerogative
reports a stall. The agent owns ``hand_frame`` and ``hand_score``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from mansoc.domain.conditioning import compliance_errors, hand_displacements
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.hand import FingerReach
from mansoc.society.agent import Agent
from mansoc.society.agents.context import (
    ConditioningModels,
    finger_capacities_many,
    reach_all,
    reach_all_frames,
    remember_reach,
)
from mansoc.society.blackboard import Blackboard
from mansoc.society.scheduler import Scheduler
from mansoc.society.state import HandFrameState, HandScoreState

__all__ = ["HandPrerogative", "HandRequest", "HandResult"]

Phase = Literal["prepare", "comply"]
_Move = tuple[float, str, Transform, dict[int, FingerReach]]  # score, label, frame, its reaches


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
        self, board: Blackboard, scheduler: Scheduler, models: ConditioningModels, **kwargs: object
    ) -> None:
        super().__init__(board, scheduler, resources=("hand_frame",), **kwargs)  # type: ignore[arg-type]
        if models.hand_frame is None:
            raise ValueError("the Hand Prerogative needs a hand frame")
        self.models = models
        self.frame: Transform = models.hand_frame
        self.translation_step = models.hand_step
        self.rotation_step = models.hand_rotation_step
        self._current: tuple[tuple[object, ...], float] | None = None
        self._write_frame(0, "start")

    def _write_frame(self, iteration: int, displacement: str) -> None:
        self.bb.write(
            "hand_frame",
            HandFrameState(
                iteration=iteration,
                position=[float(x) for x in self.frame.translation],
                quaternion_xyzw=[float(x) for x in self.frame.quaternion_xyzw],
                displacement=displacement,
            ),
        )

    def _contacts(self) -> ContactSystem:
        return self.models.contacts_from(self.bb.read("contacts"))

    def score(self, frame: Transform, cs: ContactSystem, phase: Phase) -> float | None:
        """Higher is better; ``None`` when a finger cannot reach its contact."""
        return self._scores([frame], [reach_all(self.models, frame, cs)], cs, phase)[0]

    def _scores(
        self,
        frames: list[Transform],
        reaches: list[dict[int, FingerReach]],
        cs: ContactSystem,
        phase: Phase,
    ) -> list[float | None]:
        """Each frame's score (all compliance errors in one batch); ``None``: a finger misses."""
        ok = [all(r.reachable for r in rs.values()) for rs in reaches]
        if phase == "prepare":
            return [
                float(sum(r.index for r in rs.values())) if good else None
                for rs, good in zip(reaches, ok, strict=True)
            ]
        live = [k for k, good in enumerate(ok) if good]
        caps = finger_capacities_many(
            self.models, [frames[k] for k in live], [reaches[k] for k in live]
        )
        errors = compliance_errors(cs, self.models.task, caps) if live else np.zeros(0)
        out: list[float | None] = [None] * len(frames)
        for k, e in zip(live, errors, strict=True):
            out[k] = -float(e)
        return out

    async def handle(self, request: HandRequest) -> HandResult:
        cs = self._contacts()
        key = (request.phase, tuple(cs.u), tuple(cs.v))
        if self._current is not None and self._current[0] == key:
            current: float | None = self._current[1]  # where the last move ended
        else:
            current = self.score(self.frame, cs, request.phase)
        base = float("-inf") if current is None else current
        while True:
            best: _Move | None = None
            moves = hand_displacements(self.frame, self.translation_step, self.rotation_step)
            await self.scheduler.checkpoint("conditioning")
            frames = [candidate for _, candidate in moves]
            reaches = reach_all_frames(self.models, frames, cs, remember=False)
            scores = self._scores(frames, reaches, cs, request.phase)
            for (label, candidate), s, r in zip(moves, scores, reaches, strict=True):
                if s is not None and s > base + 1e-15 and (best is None or s > best[0]):
                    best = (s, label, candidate, r)
            await self.scheduler.checkpoint("conditioning")
            if best is not None and self.models.hand_pattern_moves:
                best = self._pattern(best, [m[0] for m in moves], scores, cs, request.phase)
            if best is not None:
                self.frame = best[2]
                remember_reach(self.models, best[2], cs, best[3])  # the Finger Prerogative's next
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
        reaches = reach_all_frames(self.models, frames, cs, remember=False)
        for (label, _), frame, s, r in zip(
            tries, frames, self._scores(frames, reaches, cs, phase), reaches, strict=True
        ):
            if s is not None and s > best[0] + 1e-15:
                best = (s, label, frame, r)
        if best[1] not in labels and not best[1].endswith(" x1"):
            self.translation_step = min(2 * self.translation_step, self.models.hand_step)
            self.rotation_step = min(2 * self.rotation_step, self.models.hand_rotation_step)
        return best

    def _write_score(self, request: HandRequest, score: float, *, stalled: bool) -> None:
        self.bb.write(
            "hand_score",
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
