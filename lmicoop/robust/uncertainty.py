"""Parametric uncertainty of the agents (thesis eqs. (3.1)-(3.3), (3.27)).

Every uncertain agent matrix is its nominal value plus a perturbation taken from a
set.  The set is described by *generators*: a generator ``k`` is a scalar parameter
``theta_k`` in an interval ``[low_k, high_k]`` (containing 0) that multiplies fixed
matrices of one or several agents, so that for a scale ``eps >= 0``::

    delta M_i(eps, theta) = eps * sum_k theta_k * G_{k, i, M},    theta_k in [low_k, high_k]

``M`` is one of ``A, B, E`` (eq. (3.2)) and ``C, D, F`` (the uncertain error output
after Fig. 3.2).  Two ways to build a set:

- :meth:`Uncertainty.along`: one direction ``Delta`` (e.g. the thesis's (3.27)),
  ``theta in [0, 1]`` (or ``[-1, 1]`` with ``symmetric=True``).  ``eps = 1`` is the
  given perturbation ``Delta`` itself;
- :meth:`Uncertainty.boxes`: listed entries, each in its own interval (a box).

``eps * U`` grows with ``eps`` (every interval contains 0, so the sets are nested),
which makes the robustness margin "the largest eps" well defined.  Entries can be
declared *fixed* (e.g. the structural first row of a double integrator); a
perturbation touching a fixed entry is rejected.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import DimensionError, InputValueError
from ..validation import check_matrix, check_scalar

__all__ = ["MATRICES", "Generator", "Uncertainty", "MAX_VERTICES_GENERATORS"]

#: Agent matrices that may be perturbed.
MATRICES = ("A", "B", "C", "D", "E", "F")
#: At most this many generators per agent in a vertex enumeration (2**k vertices).
MAX_VERTICES_GENERATORS = 10


@dataclass(frozen=True, eq=False)
class Generator:
    """One uncertain parameter ``theta`` in ``[low, high]`` and the matrices it scales.

    Attributes
    ----------
    name : str
    low, high : float
        ``low <= 0 <= high``, ``low < high``.
    matrices : tuple of ((int, str), ndarray)
        ``((agent, "A"), G)``: ``theta`` times ``G`` is added to ``A_agent`` (1-based agents).
    """

    name: str
    low: float
    high: float
    matrices: tuple

    def for_agent(self, i: int) -> dict:
        """``{"A": G, ...}`` of agent ``i`` (empty when the generator does not touch it)."""
        return {key: G for (a, key), G in self.matrices if a == i}


def _agent_shapes(problem) -> tuple:
    out = []
    for ag in problem.agents:
        out.append({"A": ag.A.shape, "B": ag.B.shape, "C": ag.C.shape, "D": ag.D.shape,
                    "E": ag.E.shape, "F": ag.F.shape})
    return tuple(out)


def _key(k) -> str:
    if not isinstance(k, str):
        raise InputValueError(f"a perturbed matrix is named by a string, got {k!r}")
    kk = k[1:] if (len(k) == 2 and k[0] in "dδ") else k
    if kk not in MATRICES:
        raise InputValueError(
            f"unknown agent matrix {k!r}; perturbations may touch {', '.join(MATRICES)}"
        )
    return kk


def _agent_index(i, N: int) -> int:
    if isinstance(i, bool) or not isinstance(i, int | np.integer):
        raise InputValueError(f"agents are numbered 1..{N} (integers), got {i!r}")
    i = int(i)
    if not 1 <= i <= N:
        raise InputValueError(f"agent {i} does not exist; agents are numbered 1..{N}")
    return i


def _fixed_masks(fixed, shapes: tuple) -> tuple:
    """Per agent ``{"A": bool mask}`` from ``{"A": entries}`` (all agents) or ``{"A_2": ...}``."""
    N = len(shapes)
    masks = [dict() for _ in range(N)]
    if fixed is None:
        return tuple(masks)
    if not isinstance(fixed, Mapping):
        raise InputValueError("fixed must be a dict like {'A': [(0, 0), (0, 1)]} or "
                              "{'A_2': mask}")
    for name, spec in fixed.items():
        if not isinstance(name, str):
            raise InputValueError(f"fixed: keys are matrix names such as 'A' or 'A_2', got "
                                  f"{name!r}")
        if "_" in name:
            base, _, idx = name.partition("_")
            try:
                agents = [_agent_index(int(idx), N)]
            except ValueError:
                raise InputValueError(f"fixed: cannot read the agent in {name!r}") from None
        else:
            base, agents = name, list(range(1, N + 1))
        key = _key(base)
        for i in agents:
            shp = shapes[i - 1][key]
            try:
                arr = np.asarray(spec)
            except (TypeError, ValueError):
                raise InputValueError(
                    f"fixed entries of {key} must be (row, col) pairs or a boolean mask"
                ) from None
            if arr.dtype == bool:
                if arr.shape != shp:
                    got = "x".join(str(v) for v in arr.shape)
                    raise DimensionError(
                        f"fixed mask of {key}_{i} must be {shp[0]}x{shp[1]}, got {got}")
                mask = arr.copy()
            else:
                mask = np.zeros(shp, dtype=bool)
                if arr.size and (arr.ndim != 2 or arr.shape[1] != 2
                                 or not np.issubdtype(arr.dtype, np.integer)):
                    raise InputValueError(
                        f"fixed entries of {key} must be (row, col) integer pairs or a boolean "
                        "mask")
                for e in (tuple(int(v) for v in row) for row in arr.reshape(-1, 2)):
                    if not (0 <= e[0] < shp[0] and 0 <= e[1] < shp[1]):
                        raise DimensionError(
                            f"fixed entry {e} is outside {key}_{i} (shape {shp[0]}x{shp[1]})")
                    mask[e] = True
            prev = masks[i - 1].get(key)
            masks[i - 1][key] = mask if prev is None else (prev | mask)
    return tuple(masks)


def _check_pert(i: int, key: str, M, shapes: tuple, masks: tuple, what: str) -> np.ndarray:
    shp = shapes[i - 1][key]
    if np.ndim(M) == 1 and shp[1] == 1 and shp[0] != 1:
        M = np.reshape(M, (-1, 1))
    if np.isscalar(M) and shp == (1, 1):
        M = [[M]]
    arr = check_matrix(M, name=f"{what} d{key} of agent {i}")
    if arr.shape != shp:
        raise DimensionError(
            f"{what} d{key} of agent {i} must be {shp[0]}x{shp[1]} (the shape of {key}_{i}), "
            f"got {arr.shape[0]}x{arr.shape[1]}")
    mask = masks[i - 1].get(key)
    if mask is not None:
        hit = np.argwhere(mask & (arr != 0))
        if hit.size:
            r, c = (int(v) for v in hit[0])
            raise InputValueError(
                f"{what} d{key} of agent {i} changes entry ({r}, {c}) of {key}_{i}, which is "
                "declared fixed")
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


def _per_agent_dicts(perturbations, N: int) -> dict:
    """``{agent: {key: M}}`` from a dict keyed by agent or a length-N sequence."""
    if isinstance(perturbations, Mapping):
        items = list(perturbations.items())
    elif isinstance(perturbations, list | tuple):
        if len(perturbations) != N:
            raise InputValueError(
                f"perturbations: a list needs one entry per agent ({N}), got "
                f"{len(perturbations)}")
        items = [(i, d) for i, d in enumerate(perturbations, start=1)]
    else:
        raise InputValueError("perturbations must be {agent: {'A': dA, ...}} or a list with "
                              "one dict per agent")
    out: dict = {}
    for i, d in items:
        i = _agent_index(i, N)
        if d is None:
            continue
        if not isinstance(d, Mapping):
            raise InputValueError(f"perturbation of agent {i} must be a dict like "
                                  "{'A': dA, 'B': dB}")
        for k, M in d.items():
            out.setdefault(i, {})[_key(k)] = M
    return out


@dataclass(frozen=True, eq=False)
class Uncertainty:
    """Perturbation set ``eps * U`` around the nominal agents (Section 3.2.1).

    Build with :meth:`along` (a direction, e.g. (3.27)) or :meth:`boxes` (entries in
    intervals).  Realizations are dicts ``{"A": dA, "B": dB, ...}`` per agent.

    Attributes
    ----------
    generators : tuple of Generator
    given : tuple of dict
        Per agent, the *given* perturbation (e.g. (3.27) itself) whose perturbed loop
        is certified Hurwitz on its own; ``{}`` for an unperturbed agent.
    shapes : tuple of dict
        Per agent the shapes of ``A..F`` the set was validated against.
    fixed : tuple of dict
        Per agent ``{"A": bool mask}`` of entries declared fixed.
    kind : {"direction", "boxes"}
    name : str
    """

    generators: tuple
    given: tuple
    shapes: tuple
    fixed: tuple = ()
    kind: str = "direction"
    name: str = "uncertainty"
    meta: dict = field(default_factory=dict)

    # construction -----------------------------------------------------------
    @classmethod
    def along(cls, problem, perturbations, *, symmetric: bool = False, fixed=None,
              name: str = "direction") -> Uncertainty:
        """Perturbations ``theta * Delta``, ``theta in [0, 1]`` (``[-1, 1]`` if ``symmetric``).

        Parameters
        ----------
        problem : CORP
            Gives the agents' matrix shapes.
        perturbations : dict or list
            ``{agent: {"A": dA, "B": dB, "E": dE, "C": dC, "D": dD, "F": dF}}`` (agents
            1-based; missing matrices are unperturbed) or one such dict per agent.
        symmetric : bool
            ``theta in [-1, 1]`` instead of ``[0, 1]``.
        fixed : dict, optional
            Entries that may not change: ``{"A": [(0, 0), (0, 1)]}`` for every agent,
            ``{"A_2": bool_mask}`` for agent 2.

        Raises
        ------
        DimensionError
            A perturbation of the wrong shape.
        InputValueError
            Unknown matrix or agent, non-finite entries, a fixed entry touched.
        """
        shapes = _agent_shapes(problem)
        N = len(shapes)
        masks = _fixed_masks(fixed, shapes)
        per = _per_agent_dicts(perturbations, N)
        mats, given = [], [dict() for _ in range(N)]
        for i in sorted(per):
            for key, M in per[i].items():
                arr = _check_pert(i, key, M, shapes, masks, "perturbation")
                if np.any(arr != 0):
                    mats.append(((i, key), arr))
                    given[i - 1][key] = arr
        gen = Generator(name=name, low=-1.0 if symmetric else 0.0, high=1.0, matrices=tuple(mats))
        return cls(generators=(gen,) if mats else (), given=tuple(given), shapes=shapes,
                   fixed=masks, kind="direction", name=name, meta={"symmetric": bool(symmetric)})

    @classmethod
    def boxes(cls, problem, entries, *, fixed=None, given=None,
              name: str = "boxes") -> Uncertainty:
        """Listed entries, each in its own interval: a box of perturbations.

        Parameters
        ----------
        problem : CORP
        entries : iterable
            ``(agent, matrix, row, col, low, high)`` tuples or dicts with those keys:
            entry ``(row, col)`` (0-based) of ``matrix_agent`` moves by
            ``eps * theta``, ``theta in [low, high]``, ``low <= 0 <= high``, ``low < high``.
        fixed : dict, optional
            As in :meth:`along`.
        given : dict or list, optional
            A given perturbation (as in :meth:`along`) to certify on its own.

        Raises
        ------
        InputValueError
            An empty, reversed or sign-wrong range, an unknown matrix/agent, an entry
            declared fixed.
        DimensionError
            An entry outside the matrix.
        """
        shapes = _agent_shapes(problem)
        N = len(shapes)
        masks = _fixed_masks(fixed, shapes)
        gens = []
        for k, ent in enumerate(entries):
            if isinstance(ent, Mapping):
                try:
                    ent = (ent["agent"], ent["matrix"], ent["row"], ent["col"], ent["low"],
                           ent["high"])
                except KeyError as exc:
                    raise InputValueError(f"box entry {k}: missing key {exc}") from None
            if not isinstance(ent, list | tuple) or len(ent) != 6:
                raise InputValueError(
                    f"box entry {k}: expected (agent, matrix, row, col, low, high), got {ent!r}")
            a, key, r, c, lo, hi = ent
            i = _agent_index(a, N)
            key = _key(key)
            shp = shapes[i - 1][key]
            if isinstance(r, bool) or isinstance(c, bool) or not isinstance(r, int | np.integer) \
                    or not isinstance(c, int | np.integer):
                raise InputValueError(f"box entry {k}: row and col must be integers")
            if not (0 <= r < shp[0] and 0 <= c < shp[1]):
                raise DimensionError(
                    f"box entry {k}: ({r}, {c}) is outside {key}_{i} (shape {shp[0]}x{shp[1]})")
            lo = check_scalar(lo, name=f"box entry {k}: low")
            hi = check_scalar(hi, name=f"box entry {k}: high")
            if not lo < hi:
                raise InputValueError(
                    f"box entry {k} ({key}_{i}[{r}, {c}]): empty or reversed range "
                    f"[{lo:g}, {hi:g}]; need low < high")
            if lo > 0 or hi < 0:
                raise InputValueError(
                    f"box entry {k} ({key}_{i}[{r}, {c}]): the range [{lo:g}, {hi:g}] must "
                    "contain 0 (the nominal value), so that eps * U grows with eps")
            G = np.zeros(shp)
            G[r, c] = 1.0
            _check_pert(i, key, G, shapes, masks, f"box entry {k}:")
            G.setflags(write=False)
            gens.append(Generator(name=f"{key}_{i}[{r},{c}]", low=lo, high=hi,
                                  matrices=(((i, key), G),)))
        giv = [dict() for _ in range(N)]
        if given is not None:
            for i, d in _per_agent_dicts(given, N).items():
                for key, M in d.items():
                    arr = _check_pert(i, key, M, shapes, masks, "given perturbation")
                    if np.any(arr != 0):
                        giv[i - 1][key] = arr
        return cls(generators=tuple(gens), given=tuple(giv), shapes=shapes, fixed=masks,
                   kind="boxes", name=name)

    # queries ----------------------------------------------------------------
    @property
    def N(self) -> int:
        """Number of agents the set was built for."""
        return len(self.shapes)

    def check_problem(self, problem) -> None:
        """Raise :class:`DimensionError` unless the set was built for ``problem``'s shapes."""
        shapes = _agent_shapes(problem)
        if len(shapes) != self.N:
            raise DimensionError(
                f"the uncertainty was built for {self.N} agents, the problem has {len(shapes)}")
        for i, (a, b) in enumerate(zip(shapes, self.shapes), start=1):
            for k in MATRICES:
                if a[k] != b[k]:
                    raise DimensionError(
                        f"the uncertainty's d{k} of agent {i} is {b[k][0]}x{b[k][1]} but "
                        f"{k}_{i} is {a[k][0]}x{a[k][1]}")

    def touched(self, i: int) -> set:
        """Matrices of agent ``i`` that some generator or the given perturbation changes."""
        keys = set(self.given[i - 1])
        for g in self.generators:
            keys |= set(g.for_agent(i))
        return keys

    def relevant(self, i: int, keys) -> list:
        """Indices of generators touching agent ``i`` in one of ``keys``."""
        keys = set(keys)
        return [k for k, g in enumerate(self.generators) if keys & set(g.for_agent(i))]

    def realize(self, i: int, theta: Mapping, eps: float = 1.0) -> dict:
        """``{key: eps * sum_k theta_k G_{k, i, key}}`` for agent ``i``.

        ``theta`` maps generator indices to values (missing ones are 0); values outside
        a generator's range are rejected.
        """
        eps = self._eps(eps)
        out: dict = {}
        for k, th in theta.items():
            g = self.generators[k]
            th = float(th)
            if not g.low - 1e-12 <= th <= g.high + 1e-12:
                raise InputValueError(
                    f"theta of generator {g.name!r} must lie in [{g.low:g}, {g.high:g}], "
                    f"got {th:g}")
            for key, G in g.for_agent(i).items():
                out[key] = out.get(key, 0) + eps * th * G
        return out

    def vertices(self, i: int, keys) -> list:
        """Vertices of ``U`` projected on agent ``i``'s generators touching ``keys``.

        Returns a list of dicts ``{generator index: theta}`` (``2**k`` of them; one empty
        dict when nothing relevant is perturbed).
        """
        rel = self.relevant(i, keys)
        if len(rel) > MAX_VERTICES_GENERATORS:
            raise InputValueError(
                f"agent {i} has {len(rel)} uncertain parameters; the vertex LMI would need "
                f"2**{len(rel)} vertices (at most 2**{MAX_VERTICES_GENERATORS})")
        corners = itertools.product(*[(self.generators[k].low, self.generators[k].high)
                                      for k in rel])
        return [dict(zip(rel, c)) for c in corners]

    def given_for(self, i: int, scale: float = 1.0) -> dict:
        """The given perturbation of agent ``i`` times ``scale``."""
        scale = check_scalar(scale, name="scale")
        return {k: scale * M for k, M in self.given[i - 1].items()}

    @staticmethod
    def _eps(eps) -> float:
        eps = check_scalar(eps, name="eps")
        if eps < 0:
            raise InputValueError(f"eps scales the uncertainty set and must be >= 0, got {eps:g}")
        return eps

    def describe(self) -> str:
        """One line per generator, for reports."""
        lines = [f"{self.name} ({self.kind}, {len(self.generators)} parameter(s))"]
        for g in self.generators:
            touched = ", ".join(f"{k}_{a}" for (a, k), _ in g.matrices)
            lines.append(f"  theta[{g.name}] in [{g.low:g}, {g.high:g}] scales {touched}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (f"Uncertainty(kind={self.kind!r}, name={self.name!r}, N={self.N}, "
                f"parameters={len(self.generators)})")
