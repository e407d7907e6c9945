"""Parameters of the islanded microgrid of thesis Section 8.4 (eq. (8.59), Fig. 8.7).

Everything the thesis prints is used as printed; every value it omits is chosen
here, with the reason, and listed in ``docs/microgrid.md``:

=====================  ===============  ==================================================
value                  choice           why
=====================  ===============  ==================================================
nominal set points     ``V_n = 380 V``, the droop's no-load point is the rated operating
                       ``f_n = 60 Hz``  point; under load (8.3) lowers V and f below it
power filter cut-off   ``omega_c =``    ``2 pi 5 Hz``: a usual choice for the P/Q low-pass
                       ``31.4 rad/s``   filters of (8.8) (far below the 60 Hz and PWM ripple)
inner PI loops         ``K_PV, K_IV,``  (8.5)-(8.6) assume fast voltage/current loops but
                       ``K_PC, K_IC``   give no gains; values of the usual size for this
                                        LC filter (Pogaku et al. 2007), verified by us to
                                        make every DG locally well damped
load R, L              from P, Q        ``Z = V^2 / conj(S)`` at ``V = 380 V``, 60 Hz, with
                                        the thesis's power convention ``P = V_d I_d + V_q I_q``
=====================  ===============  ==================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from ..errors import InputValueError
from ..validation import check_scalar

__all__ = [
    "DGParams",
    "Line",
    "Load",
    "MicrogridParams",
    "thesis_microgrid",
    "OMEGA_N",
    "V_REF",
    "F_REF",
]

#: Reference set points of Section 8.4.
V_REF = 380.0
F_REF = 60.0
OMEGA_N = 2.0 * math.pi * F_REF


def _pos(x, name, *, allow_zero=False):
    x = check_scalar(x, name=name)
    if x < 0 or (x == 0 and not allow_zero):
        rel = ">= 0" if allow_zero else "> 0"
        what = "negative" if x < 0 else "zero"
        raise InputValueError(f"{name} must be {rel}, got {x} ({what})")
    return x


@dataclass(frozen=True)
class DGParams:
    """One inverter-based DG: droop (8.3), power filter (8.8), LC filter and coupler (8.9)-(8.14).

    Parameters
    ----------
    mP, nQ : float
        Frequency and voltage droop gains (rad/s/W, V/Var), ``> 0``.
    Rf, Lf, Cf : float
        LC output filter (ohm, H, F); ``Rf >= 0``, ``Lf, Cf > 0``.
    Rc, Lc : float
        Coupling inductor (ohm, H); ``Rc >= 0``, ``Lc > 0``.
    omega_c : float
        Cut-off of the power low-pass filters (8.8), rad/s.
    KPV, KIV, KPC, KIC, F : float
        Inner PI voltage and current controllers and current feed-forward gain
        (standard structure of Pogaku et al. 2007); integral gains ``> 0``, others ``>= 0``.
    V_n, omega_n : float
        Nominal (primary) set points of (8.3) before secondary control.
    name : str
    """

    mP: float
    nQ: float
    Rf: float
    Lf: float
    Cf: float
    Rc: float
    Lc: float
    omega_c: float = 2.0 * math.pi * 5.0
    KPV: float = 0.1
    KIV: float = 420.0
    KPC: float = 15.0
    KIC: float = 20000.0
    F: float = 0.75
    V_n: float = V_REF
    omega_n: float = OMEGA_N
    name: str = "DG"

    def __post_init__(self):
        w = f"{self.name}: "
        for key in ("mP", "nQ"):
            object.__setattr__(self, key, _pos(getattr(self, key), w + f"droop gain {key}"))
        for key in ("Lf", "Cf", "Lc"):
            object.__setattr__(self, key, _pos(getattr(self, key), w + f"filter/coupler {key}"))
        for key in ("Rf", "Rc"):
            object.__setattr__(self, key, _pos(getattr(self, key), w + f"resistance {key}",
                                               allow_zero=True))
        object.__setattr__(self, "omega_c", _pos(self.omega_c, w + "power filter omega_c"))
        for key in ("KPV", "KPC", "F"):
            object.__setattr__(self, key, _pos(getattr(self, key), w + f"inner-loop gain {key}",
                                               allow_zero=True))
        for key in ("KIV", "KIC"):
            object.__setattr__(self, key, _pos(getattr(self, key), w + f"inner-loop gain {key}"))
        object.__setattr__(self, "V_n", _pos(self.V_n, w + "nominal voltage V_n"))
        object.__setattr__(self, "omega_n", _pos(self.omega_n, w + "nominal frequency omega_n"))


@dataclass(frozen=True)
class Line:
    """Distribution line between buses ``a`` and ``b`` (1-based), (8.16)-(8.17)."""

    a: int
    b: int
    R: float
    L: float

    def __post_init__(self):
        for key in ("a", "b"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputValueError(f"line bus {key} must be a positive integer, got {v!r}")
        if self.a == self.b:
            raise InputValueError(f"line {self.a}-{self.b} connects a bus to itself")
        object.__setattr__(self, "R", _pos(self.R, f"line {self.a}-{self.b}: R",
                                           allow_zero=True))
        object.__setattr__(self, "L", _pos(self.L, f"line {self.a}-{self.b}: L"))


@dataclass(frozen=True)
class Load:
    """Series RL load at ``bus`` (1-based), (8.18)-(8.19)."""

    bus: int
    R: float
    L: float

    def __post_init__(self):
        if isinstance(self.bus, bool) or not isinstance(self.bus, int) or self.bus < 1:
            raise InputValueError(f"load bus must be a positive integer, got {self.bus!r}")
        object.__setattr__(self, "R", _pos(self.R, f"load at bus {self.bus}: R",
                                           allow_zero=True))
        object.__setattr__(self, "L", _pos(self.L, f"load at bus {self.bus}: L"))

    @classmethod
    def from_power(cls, bus: int, P: float, Q: float, *, V: float = V_REF,
                   omega: float = OMEGA_N) -> Load:
        """Series RL drawing ``P + jQ`` at voltage magnitude ``V`` (``Z = V^2 / conj(S)``)."""
        P = _pos(P, f"load at bus {bus}: P", allow_zero=True)
        Q = _pos(Q, f"load at bus {bus}: Q")
        V = _pos(V, "load voltage V")
        S2 = P * P + Q * Q
        R = V * V * P / S2
        X = V * V * Q / S2
        return cls(bus, R, X / omega)

    def power_at(self, V: float = V_REF, omega: float = OMEGA_N) -> tuple[float, float]:
        """``(P, Q)`` drawn at voltage magnitude ``V`` (thesis power convention)."""
        X = omega * self.L
        Z2 = self.R**2 + X**2
        return V * V * self.R / Z2, V * V * X / Z2


@dataclass(frozen=True)
class MicrogridParams:
    """DGs (DG ``i`` at bus ``i``), lines and loads, plus the reference set points.

    DG 1's ``(d-q)`` frame is the common ``(D-Q)`` frame (``omega_com = omega_1``).
    """

    dgs: tuple
    lines: tuple
    loads: tuple
    V_ref: float = V_REF
    f_ref: float = F_REF
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        dgs = tuple(self.dgs)
        if not dgs or not all(isinstance(d, DGParams) for d in dgs):
            raise InputValueError("dgs must be a non-empty sequence of DGParams")
        lines, loads = tuple(self.lines), tuple(self.loads)
        n = len(dgs)
        for ln in lines:
            if not isinstance(ln, Line):
                raise InputValueError("lines must be Line objects")
            if max(ln.a, ln.b) > n:
                raise InputValueError(f"line {ln.a}-{ln.b}: bus {max(ln.a, ln.b)} > {n} buses")
        for ld in loads:
            if not isinstance(ld, Load):
                raise InputValueError("loads must be Load objects")
            if ld.bus > n:
                raise InputValueError(f"load at bus {ld.bus}: only {n} buses")
        object.__setattr__(self, "dgs", dgs)
        object.__setattr__(self, "lines", lines)
        object.__setattr__(self, "loads", loads)
        object.__setattr__(self, "V_ref", _pos(self.V_ref, "V_ref"))
        object.__setattr__(self, "f_ref", _pos(self.f_ref, "f_ref"))
        # the electrical network must connect every bus (else a DG is islanded alone)
        import networkx as nx

        grid = nx.Graph()
        grid.add_nodes_from(range(1, n + 1))
        grid.add_edges_from((ln.a, ln.b) for ln in lines)
        if not set(range(1, n + 1)) <= nx.node_connected_component(grid, 1):
            raise InputValueError("the lines do not connect every bus of the microgrid")

    @property
    def N(self) -> int:
        return len(self.dgs)

    @property
    def omega_ref(self) -> float:
        return 2.0 * math.pi * self.f_ref

    def with_dgs(self, **changes) -> MicrogridParams:
        """Copy with the same change applied to every DG (e.g. ``omega_c=50``)."""
        return replace(self, dgs=tuple(replace(d, **changes) for d in self.dgs))


def thesis_microgrid(**dg_overrides) -> MicrogridParams:
    """The 4-DG microgrid of Section 8.4: parameters (8.59), network of Fig. 8.7.

    DGs 1, 2: ``mP = 9.4e-5``, ``nQ = 1.3e-3``; DGs 3, 4: ``mP = 12.5e-5``,
    ``nQ = 1.5e-3``; every DG ``Rc = 0.3``, ``Lc = 35.35e-3``, ``Rf = 0.1``,
    ``Lf = 2.25e-3``, ``Cf = 50e-6``.  Lines 1-2, 2-3, 3-4 with ``R = 0.23`` and
    ``L = 318e-6, 1847e-6, 318e-6``.  Loads at bus 1 (12 kW, 12 kVar) and bus 3
    (15.3 kW, 7.6 kVar), turned into series RL at 380 V.  ``dg_overrides``
    replace DG fields (e.g. ``omega_c=...``) for every DG.
    """
    common = dict(Rc=0.3, Lc=35.35e-3, Rf=0.1, Lf=2.25e-3, Cf=50e-6)
    small = dict(KPV=0.05, KIV=390.0, KPC=10.5, KIC=16000.0)
    dgs = []
    for i in range(1, 5):
        if i <= 2:
            kw = dict(mP=9.4e-5, nQ=1.3e-3, **common)
        else:
            kw = dict(mP=12.5e-5, nQ=1.5e-3, **common, **small)
        kw.update(dg_overrides)
        dgs.append(DGParams(name=f"DG {i}", **kw))
    lines = (Line(1, 2, 0.23, 318e-6), Line(2, 3, 0.23, 1847e-6), Line(3, 4, 0.23, 318e-6))
    loads = (Load.from_power(1, 12e3, 12e3), Load.from_power(3, 15.3e3, 7.6e3))
    return MicrogridParams(tuple(dgs), lines, loads,
                           meta={"source": "thesis (8.59), Fig. 8.7"})
