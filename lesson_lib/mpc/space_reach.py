"""The reach test in space: can the cup's opening be at this point at all?  Lesson 12.

The cheap first half of the feasibility check (``space_feasibility``), for many points of a
predicted flight at once.  A point p is

* ``out_of_reach`` when the wrist cannot get near enough: with the cup's opening at p and its
  axis a, the wrist (the origin of the last link, on the cup's axis ``arm.cup_to_wrist`` = L
  behind the opening) is at c = p - L a, and it is never farther than ``arm.wrist_reach``
  = R from the shoulder (panda_joint2's axis).  Of the axes a within the cone around the
  ball's incoming direction d, the one nearest to u = (p - s) / |p - s| brings the wrist
  closest; with r = |p - s| and theta the angle between d and u, the nearest wrist is

      |c - s| = |r - L|                                       if theta <= alpha
      |c - s|^2 = r^2 + L^2 - 2 r L cos(theta - alpha)          otherwise,

  and the point is out of reach when that exceeds R (a necessary condition only: the
  joints' limits may forbid what this distance allows);
* ``below_table`` when within reach but z < the table's height (``cup_min_height_m``): the cup
  would have to go through the table the pedestal stands on, or the floor;
* ``self_collision`` when above the table but the cup would be in the arm's own base: the
  links that stay on the vertical axis through the shoulder (the base and the first link)
  are a capsule around that axis, from ``arm.base_column``'s bottom to its top, of radius
  R_b; the cup is a capsule around its axis from the opening p back to its back plate
  p - D a (D the cup's depth), of radius R_c (``arm.cup_radius``, the cup's half width),
  and the wrist behind it one from there to c = p - L a, of radius R_w (``arm.wrist_radius``),
  with a the axis of the cone that leaves them the most room: the one nearest the horizontal
  direction from p towards the base's axis (the opening facing the base, the cup and the wrist
  behind it, away from it); the point collides when even then the cup's segment comes closer
  to the column's than R_b + R_c, or the wrist's closer than R_b + R_w (``segment_distance``).
  Like the reach, a necessary condition: a test of the one cup pose that gives the most
  room, not of every joint vector that puts the cup at p (the links between may still meet);
* ``feasible`` otherwise (which is necessary, not sufficient: the timing is the OCP's to say).
"""

from __future__ import annotations

import math
from enum import Enum
from typing import Any

import numpy as np

from lesson_lib.mpc.space_config import SpaceMPCConfig


class MeetingReason(str, Enum):
    """Why a predicted flight can or cannot be met (the values are the records' ``reason``;
    those the planar course has too are spelt as its ``core.outcomes.Reason``)."""

    FEASIBLE = "feasible"
    OUT_OF_REACH = "out_of_reach"
    BELOW_TABLE = "below_table"
    SELF_COLLISION = "self_collision"
    NOT_IN_TIME = "not_in_time"
    NO_MEETING = "no_meeting"  # no time of the window is left to look at
    ESTIMATION_FAILED = "estimation_failed"


def nearest_wrist_distance(arm: Any, points: np.ndarray, directions: np.ndarray, cone_half_angle: float) -> np.ndarray:
    """|c - s| of the module's docstring for each point (M, 3) and unit incoming direction
    (M, 3), for a cone of half angle ``cone_half_angle`` (rad)."""
    offset = np.asarray(points, dtype=float).reshape(-1, 3) - np.asarray(arm.shoulder, dtype=float)
    r = np.linalg.norm(offset, axis=1)
    u = offset / np.maximum(r, 1e-12)[:, None]
    theta = np.arccos(np.clip(np.sum(u * np.asarray(directions, dtype=float).reshape(-1, 3), axis=1), -1.0, 1.0))
    L = arm.cup_to_wrist
    tilted = np.sqrt(np.maximum(r * r + L * L - 2.0 * r * L * np.cos(theta - cone_half_angle), 0.0))
    return np.where(theta <= cone_half_angle, np.abs(r - L), tilted)


def nearest_cup_axis(targets: np.ndarray, directions: np.ndarray, cone: float) -> np.ndarray:
    """a* (M, 3): the unit axis within ``cone`` (rad) of the incoming direction d nearest to
    the unit direction u (``targets``): u itself inside the cone, else d turned by the cone's
    half angle towards u (in the plane of d and u)."""
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    u = np.asarray(targets, dtype=float).reshape(-1, 3)
    along = np.sum(u * d, axis=1)
    across = u - along[:, None] * d
    width = np.linalg.norm(across, axis=1)
    w = across / np.maximum(width, 1e-12)[:, None]
    turned = math.cos(cone) * d + math.sin(cone) * w
    inside = along >= math.cos(cone)
    return np.where(inside[:, None], u, turned)


def segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """The least distance between the segments [a0, a1] and [b0, b1] (each (M, 3)): minimise
    |a0 + s (a1 - a0) - b0 - t (b1 - b0)| over s, t in [0, 1], by the closest points of the
    two lines clamped to the segments (t for the clamped s, then s for the clamped t)."""
    u, v, w0 = a1 - a0, b1 - b0, a0 - b0
    a, b, c = np.sum(u * u, 1), np.sum(u * v, 1), np.sum(v * v, 1)
    d, e = np.sum(u * w0, 1), np.sum(v * w0, 1)
    det = a * c - b * b
    safe = np.maximum(det, 1e-12)
    s = np.where(det > 1e-12, np.clip((b * e - c * d) / safe, 0.0, 1.0), 0.0)
    t = np.clip((b * s + e) / np.maximum(c, 1e-12), 0.0, 1.0)
    s = np.clip((b * t - d) / np.maximum(a, 1e-12), 0.0, 1.0)
    return np.linalg.norm(w0 + s[:, None] * u - t[:, None] * v, axis=1)


def cup_in_base(arm: Any, points: np.ndarray, directions: np.ndarray, cone: float) -> np.ndarray:
    """Whether the cup-and-wrist capsule at each point meets the base's column (the module's
    docstring), as a boolean array."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    shoulder = np.asarray(arm.shoulder, dtype=float)
    bottom, top, radius = arm.base_column
    towards = np.column_stack([shoulder[:2] - p[:, :2], np.zeros(p.shape[0])])
    towards /= np.maximum(np.linalg.norm(towards, axis=1), 1e-12)[:, None]
    axis = nearest_cup_axis(towards, directions, cone)
    back, wrist = p - arm.cup_depth * axis, p - arm.cup_to_wrist * axis
    b0 = np.broadcast_to(shoulder + [0.0, 0.0, bottom], p.shape)
    b1 = np.broadcast_to(shoulder + [0.0, 0.0, top], p.shape)
    cup = segment_distance(p, back, b0, b1) < radius + arm.cup_radius
    return cup | (segment_distance(back, wrist, b0, b1) < radius + arm.wrist_radius)


def reach_verdicts(arm: Any, points: np.ndarray, directions: np.ndarray, config: SpaceMPCConfig) -> np.ndarray:
    """The module's verdict for each point (M, 3) met facing the unit incoming direction
    (M, 3), as an array of ``MeetingReason`` values.  ``arm.shoulder`` is the shoulder's
    world position; the base's column is vertical through it."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    wrist = nearest_wrist_distance(arm, p, directions, math.radians(config.cone_half_angle_deg))
    verdict = np.full(p.shape[0], MeetingReason.FEASIBLE.value, dtype=object)
    finite = np.all(np.isfinite(p), axis=1)
    in_base = np.zeros(p.shape[0], dtype=bool)
    cone = math.radians(config.cone_half_angle_deg)
    in_base[finite] = cup_in_base(arm, p[finite], np.asarray(directions, dtype=float).reshape(-1, 3)[finite], cone)
    verdict[in_base] = MeetingReason.SELF_COLLISION.value
    verdict[p[:, 2] < config.cup_min_height_m] = MeetingReason.BELOW_TABLE.value
    verdict[~(wrist <= arm.wrist_reach)] = MeetingReason.OUT_OF_REACH.value
    verdict[~np.all(np.isfinite(p), axis=1)] = MeetingReason.ESTIMATION_FAILED.value
    return verdict


def cup_clears_table(
    arm: Any, points: np.ndarray, directions: np.ndarray, config: SpaceMPCConfig, links: bool = True
) -> np.ndarray:
    """Can the cup's opening sit on each point (M, 3), its axis a within the cone around the
    incoming direction d (M, 3), with its back plate's corners and (``links``) the origins on
    its axis behind it (the flange, c = ``cup_depth`` back, and the wrist, ``cup_to_wrist``
    back) above their least heights, as the OCP's last node asks?  Each row depends on a's
    height a_z alone (w = ``cup_radius``, the plate's half width; the plate turned about a at
    its best, its corners' lowest z is p_z - c a_z - w sqrt(1 - a_z^2)):

        p_z - c a_z - w sqrt(1 - a_z^2) >= h_plate,   p_z - c a_z >= h_link,   p_z - c_w a_z >= h_link,

    with a_z in [lo, hi] = [sin(e - cone), sin(e + cone)], e = d's elevation.  The links' rows
    bound a_z from above (a_z <= m); the plate's left side is convex in a_z, so it holds
    somewhere on [lo, m] exactly when it holds at lo or at m.  A necessary condition (within
    1 mm): where it fails no plan exists, so the scan need not solve there."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    elevation = np.arcsin(np.clip(d[:, 2] / np.linalg.norm(d, axis=1), -1.0, 1.0))
    cone = math.radians(config.cone_half_angle_deg)
    lo = np.sin(np.maximum(elevation - cone, -0.5 * math.pi))
    hi = np.sin(np.minimum(elevation + cone, 0.5 * math.pi))
    margin, z = 1e-3, p[:, 2]
    if links:
        room = z - config.link_min_height_m + margin
        hi = np.minimum(hi, np.minimum(room / arm.cup_depth, room / arm.cup_to_wrist))

    def plate_clear(a_z: np.ndarray) -> np.ndarray:
        lowest = z - arm.cup_depth * a_z - arm.cup_radius * np.sqrt(np.maximum(1.0 - a_z * a_z, 0.0))
        return lowest >= config.cup_back_min_height_m - margin

    return (lo <= hi) & (plate_clear(lo) | plate_clear(np.maximum(hi, lo)))


def verdict_summary(verdicts: np.ndarray) -> str:
    """Why no point of a flight is within reach, in one reason: ``self_collision`` if some
    points fail only by being in the base, else ``below_table`` if some are within reach but
    below the table, else ``out_of_reach`` (``no_meeting`` for no points at all)."""
    found = set(np.asarray(verdicts).tolist())
    if not found:
        return MeetingReason.NO_MEETING.value
    for reason in (MeetingReason.FEASIBLE, MeetingReason.SELF_COLLISION, MeetingReason.BELOW_TABLE):
        if reason.value in found:
            return reason.value
    if found == {MeetingReason.ESTIMATION_FAILED.value}:
        return MeetingReason.ESTIMATION_FAILED.value
    return MeetingReason.OUT_OF_REACH.value
