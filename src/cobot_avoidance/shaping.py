"""Safety shaping: the radius ramp r(v_0) of Fig. 4a and the activation factor a_v of eq. (13)."""

from __future__ import annotations

from .params import Params


def safety_radius(speed: float, params: Params) -> float:
    """Radius r of a link's region of influence, in [m], for an obstacle speed in [m/s] (Fig. 4a).

    r = r_inf for speed ≤ v_inf, r = r_sup for speed ≥ v_sup, linear in between.
    """
    if speed <= params.v_inf:
        return params.r_inf
    if speed >= params.v_sup:
        return params.r_sup
    t = (speed - params.v_inf) / (params.v_sup - params.v_inf)
    return params.r_inf + t * (params.r_sup - params.r_inf)


def activation(d_o: float, r: float, r_min: float) -> float:
    """Activation factor a_v of eq. (13), for a distance d_o and radii r > r_min, in [m].

    a_v = 1 for d_o ≤ r_min, ((d_o − r) / (r_min − r))² for r_min < d_o < r, 0 for d_o ≥ r.
    """
    if d_o <= r_min:
        return 1.0
    if d_o >= r:
        return 0.0
    return ((d_o - r) / (r_min - r)) ** 2
