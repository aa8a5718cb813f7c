"""The Finger Prerogative's reach, vectorised: fingers of one kinematic model at many points.

:func:`reach_group` answers, for ``N`` rows of one finger kinematic model (its workspace model
seeding the inverse kinematics), whether each point is reached from each base frame, with the
joints, the weighted index, the joint points and the links' clearance to the object surface — the
link samples leave out the distal link's last fifth, which meets the contact. The numpy
definition is compiled (``_bindings.reach_rows``) where the kernels are in use; a shape the kernel
does not know gets its clearance from the surface's own ``signed_distance``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mansoc.domain import _bindings, kernel_args, kernels
from mansoc.domain.finger import FingerModel
from mansoc.domain.objects import Surface
from mansoc.domain.workspace import WorkspaceModel

__all__ = ["GroupReach", "into_frames", "links_clearance", "reach_group"]

FloatArray = NDArray[np.float64]


def _link_samples() -> FloatArray:
    # Seven points along each of the four links (base → abduction axis → three phalanges), the
    # distal one to four fifths of its length, as weights on the five joint points: (28, 5).
    weights = np.zeros((4, 7, 5))
    for link in range(4):
        a = np.linspace(0.0, 0.8 if link == 3 else 1.0, 7)
        weights[link, :, link] = 1.0 - a
        weights[link, :, link + 1] = a
    out = weights.reshape(28, 5)
    out.setflags(write=False)
    return out


_LINK_SAMPLES = _link_samples()


def links_clearance(points: FloatArray, surface: Surface) -> FloatArray:
    """Smallest signed distance of each finger's links ``(N, 5, 3)`` to ``surface``: the links
    sampled along their length, the last fifth of the distal link, which meets the contact,
    left out."""
    samples = _LINK_SAMPLES @ points  # (N, 28, 3)
    d = surface.signed_distance(samples.reshape(-1, 3)).reshape(len(points), -1)
    return np.asarray(d.min(axis=1), dtype=float)


@dataclass(frozen=True, eq=False)
class GroupReach:
    """:func:`reach_group`'s answer for ``N`` rows: targets in the fingers' base frames
    ``(N, 3)``, reachable, joints ``(N, 4)``, weighted index, residual, the joint points
    ``(N, 5, 3)`` in the points' frame (where reachable) and the links' clearance to the
    surface (inf where not reachable or without a surface)."""

    targets: FloatArray
    reachable: NDArray[np.bool_]
    joints: FloatArray
    index: FloatArray
    residual: FloatArray
    points: FloatArray
    clearance: FloatArray


def _rows_clearance(
    pts: FloatArray, reachable: NDArray[np.bool_], surface: Surface | None
) -> FloatArray:
    """Each reaching row's link clearance to ``surface`` (inf elsewhere, or without one)."""
    clearance = np.full(len(reachable), np.inf)
    hits = np.flatnonzero(reachable)
    if surface is not None and hits.size:
        clearance[hits] = links_clearance(pts[hits], surface)
    return clearance


def _group_compiled(
    rot: FloatArray,
    shift: FloatArray,
    points: FloatArray,
    workspace: WorkspaceModel,
    model: FingerModel,
    surface: Surface | None,
) -> GroupReach:
    shape = kernel_args.clearance_shape(surface)
    targets, reachable, joints, index, residual, pts, clearance = _bindings.reach_rows(
        rot,
        shift,
        points,
        workspace.kernel_arguments(model),
        surface=shape,
        samples=_LINK_SAMPLES,
    )
    if surface is not None and shape[0] < 0:  # a shape the kernel does not know
        clearance = _rows_clearance(pts, reachable, surface)
    return GroupReach(targets, reachable, joints, index, residual, pts, clearance)


@kernels.fast_path(_group_compiled)
def reach_group(
    rot: FloatArray,
    shift: FloatArray,
    points: FloatArray,
    workspace: WorkspaceModel,
    model: FingerModel,
    surface: Surface | None,
) -> GroupReach:
    """Points ``(N, 3)`` reached by fingers of one kinematic ``model`` (its ``workspace``)
    from base frames ``(N, 3, 3)``, ``(N, 3)`` given in the points' frame, with the links'
    clearance to ``surface``."""
    targets = into_frames(rot, shift, points)
    # A non-finite target reaches nothing (as the kernel skips it), and has no bin to look up.
    reachable = np.zeros(len(targets), dtype=bool)
    joints = np.full((len(targets), 4), np.nan)
    index, residual = np.zeros(len(targets)), np.full(len(targets), np.inf)
    finite = np.flatnonzero(np.isfinite(targets).all(axis=1))
    (reachable[finite], joints[finite], index[finite], residual[finite]) = workspace.solve_arrays(
        model, targets[finite]
    )
    pts = np.zeros((len(reachable), 5, 3))
    hits = np.flatnonzero(reachable)
    if hits.size:
        local = model.joint_points(joints[hits])
        pts[hits] = np.einsum("nij,nkj->nki", rot[hits], local) + shift[hits][:, None]
    clearance = _rows_clearance(pts, reachable, surface)
    return GroupReach(targets, reachable, joints, index, residual, pts, clearance)


def into_frames(rot: FloatArray, shift: FloatArray, points: FloatArray) -> FloatArray:
    """Points ``(n, 3)`` into frames ``(R, t)`` ``(n, 3, 3)``, ``(n, 3)``: ``Rᵀ (p − t)``."""
    return np.asarray(np.einsum("nji,nj->ni", rot, points.reshape(-1, 3) - shift))
