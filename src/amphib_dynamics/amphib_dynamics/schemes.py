"""The six side-body schemes a-f of Table 1 of [Luo] as named presets.

Table 1 gives the distance (m) between the front and the rear side bodies and the main
body; the side bodies themselves (four boxes, front/rear, left/right) are those of
:class:`amphib_dynamics.roll.RollParams`. A larger gap moves the side bodies' water plane,
mass and added mass further out: the restoring lever (``BM`` grows with the gap squared)
and the roll inertia both grow, the restoring faster, so the model predicts **shorter
natural periods for larger gaps** (schemes a < b < c ~ d < e < f), as the paper reports for
schemes a and b (sec. 4.3, 5), and **more damping** (radiation and eddy damping of the side
bodies grow with the lever squared and cubed), plus a longer delay of the wave reflected
between side body and hull (``2 gap / c_g``). See docs/roll-tank.md for the numbers.

References
----------
.. [Luo] Luo, Song & Li (2020), Table 1 and sec. 3.4.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from amphib_dynamics.roll import RollParams

__all__ = ['SCHEMES', 'SideBodyLayout', 'apply_scheme', 'get_scheme']


@dataclass(frozen=True)
class SideBodyLayout:
    """Front/rear side body - main body distances of one scheme (m)."""

    name: str
    front_gap_m: float
    rear_gap_m: float

    def __post_init__(self) -> None:
        for attr in ('front_gap_m', 'rear_gap_m'):
            v = getattr(self, attr)
            if not 0.0 <= v <= 4.0:
                raise ValueError(f'SideBodyLayout.{attr} = {v} m: valid range 0 .. 4 m')


#: Table 1 of [Luo]: scheme -> (front, rear) distance to the main body, m.
SCHEMES: dict[str, SideBodyLayout] = {
    'a': SideBodyLayout('a', 1.5, 1.5),
    'b': SideBodyLayout('b', 0.9, 1.5),
    'c': SideBodyLayout('c', 0.4, 1.5),
    'd': SideBodyLayout('d', 0.9, 0.9),
    'e': SideBodyLayout('e', 0.4, 0.9),
    'f': SideBodyLayout('f', 0.4, 0.4),
}


def get_scheme(name: str) -> SideBodyLayout:
    """The layout of scheme ``name`` ('a' .. 'f'); ValueError naming the valid ones."""
    try:
        return SCHEMES[name]
    except KeyError:
        raise ValueError(f'scheme {name!r}: valid schemes are {", ".join(SCHEMES)}') from None


def apply_scheme(params: RollParams, scheme: str | SideBodyLayout) -> RollParams:
    """``params`` with the side bodies moved to the scheme's gaps."""
    lay = get_scheme(scheme) if isinstance(scheme, str) else scheme
    return replace(params, front_gap_m=lay.front_gap_m, rear_gap_m=lay.rear_gap_m)
