"""The bound of one collision-barrier condition, read by both of the barrier's
implementations (``control.barrier`` and, compiled with numba, ``compiled.barrier``
and ``compiled.links``).

A condition ``n . a >= b`` keeps ``h = d - margin >= 0`` through
``h'' + k1 h' + k0 h >= 0`` (``control.barrier``). With ``k1 = 2 lambda, k0 =
lambda^2`` that lets a point that is already close and fast go on towards the
obstacle for a while: held to the condition from ``h(0)``, ``h'(0)``, its least
``h`` is ``(c / lambda) exp(-lambda t*)`` at ``t* = 1 / lambda - h(0) / c`` with
``c = h'(0) + lambda h(0) < 0``. A sphere appearing 3 mm from
the flange of an arm moving at 0.3 m/s towards it (``h(0)`` -1.9 mm, ``lambda``
15) gives -8.8 mm: the 5 mm margin does not hold and the link touches; braking
at ``max_acceleration`` (7.5 m/s^2, 6 mm to stop) cannot prevent it either.

So with ``emergency_gain`` ``g > lambda``, a condition whose least ``h`` would
fall below half the margin short of the surface (``-margin / 2``) also holds
with a double pole at ``-g``, ``h'' + 2 g h' + g^2 h >= 0``, and ``b`` is the
larger of the two bounds: the stiff one takes over only for a point the soft
condition has not held (an obstacle appearing close to a fast point or link),
not for the small excursions of a link row between joint-state updates. The
filter may then exceed ``max_acceleration`` up to ``barrier_emergency_acceleration``.
Once the approach is arrested (the soft condition would take the point no more
than a quarter of the margin further) and for a point already touching (an
obstacle appearing inside a link), the soft bound leads again: with the stiff
one held while a link rested against a sphere that had appeared inside it, the
barrier braked at 40 m/s^2 every tick and the flange stayed stuck on the sphere
with the goal 63 cm away (held-out physics seed 17, scene 20), where the soft
bound leads it out and on to the goal.
"""
import math


def condition_bound(h: float, hdot: float, margin: float, k0: float, k1: float, emergency_gain: float):
    """``(b, stiff)``: the bound of ``n . a >= b`` for ``h = d - margin`` and its rate ``hdot``:
    the soft ``-k1 hdot - k0 h``, or, with ``emergency_gain`` ``g > 0`` where the point is not yet
    touching (``h > -margin``), the soft condition would let ``h`` fall below ``-margin / 2`` and by
    more than ``margin / 4`` (its least ``h`` with ``lambda = k1 / 2``) and the stiff ``-2 g hdot -
    g^2 h`` is the larger, the stiff one; ``stiff`` tells which."""
    soft = -k1 * hdot - k0 * h
    if emergency_gain <= 0.0:
        return soft, False
    hard = -2.0 * emergency_gain * hdot - emergency_gain * emergency_gain * h
    if hard <= soft or h <= -margin:  # touching already: the soft condition's way out, not a harder push
        return soft, False
    lam = 0.5 * k1
    least = h
    c = hdot + lam * h
    if lam > 0.0 and c < 0.0:  # heading below zero: the least h at t* (if ahead)
        t = 1.0 / lam - h / c
        if t > 0.0:
            least = min(h, (c / lam) * math.exp(-lam * t))
    # the soft condition would let the point on to within half the margin of contact, and a quarter
    # of the margin further than it is: once its approach is arrested, the soft bound leads it again
    if least < -0.5 * margin and h - least > 0.25 * margin:
        return hard, True
    return soft, False
