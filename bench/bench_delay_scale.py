"""Delay certificates at network size (issue 13): certified bound vs exact margin, time, memory.

Run:  .venv/bin/python bench/bench_delay_scale.py [--quick] [--only SUBSTRING[,SUBSTRING...]]
      [--json OUT] [--timeout SECONDS_PER_CASE]

Networks: ``N`` observers of the leader ``S = blkdiag([[0,-1],[1,0]], [[0,-2],[2,0]])``
(``q = 4``) on a directed ring plus chords (agent ``i`` hears ``i - 1`` and, for ``N > 3``,
``i - N // 2``); observer error (7.4).

* *identical* agents: every agent measures ``y = [1 0 1 0] w`` with the same gain, ``mu =
  0.5``; one common delay (constant or fast-varying): exact decoupling
  (:mod:`lmicoop.delay.decouple`), side by side with the monolithic path where it fits;
* *heterogeneous* agents as in the thesis ch. 7: agents cycle through "measures ``w_1``",
  "measures ``w_2``", "no leader link" (``G_i C_wi`` = the projector), ``mu = 0.06``; one
  delay per link with the links split over three delay classes (ratios 1, 3/4, 1/2);
  agent-block-diagonal LK matrices and SCS (:mod:`lmicoop.delay.structured`);
* the dense random 12-state, 5-delay system of issue 13 (monolithic path).

Every case runs in a fresh subprocess (peak memory = that process's ``ru_maxrss``).  The
network builders here are local stand-ins for ``lmicoop.delay.network`` (another branch).
One BLAS thread.  Timings depend on the machine's load (printed).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.linalg import block_diag  # noqa: E402

S = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]], dtype=float)
Q = 4
RATIOS = (1.0, 0.75, 0.5)


def ring_links(N):
    """Links ``(i, j)``: agent ``i`` hears ``j`` (0-based), ring plus chord."""
    out = [(i, (i - 1) % N) for i in range(N)]
    if N > 3:
        out += [(i, (i - N // 2) % N) for i in range(N)]
    return out


def network(N, kind, delays):
    """Observer error (7.4) of the ring-plus-chords network (a local stand-in builder).

    ``kind``: "identical" or "hetero"; ``delays``: "common" or "classes" (link ``l`` gets
    ratio ``RATIOS[l % 3]``; leader measurement delays ratio 1).
    """
    from lmicoop.delay import DelaySystem

    if kind == "identical":
        mu = 0.5
        gcs = [np.outer([1.0, 0.5, 1.0, 0.5], [1.0, 0.0, 1.0, 0.0])] * N
    else:
        mu = 0.06
        P1, P2 = np.diag([1.0, 1, 0, 0]), np.diag([0.0, 0, 1, 1])
        gcs = [(P1, P2, np.zeros((4, 4)))[i % 3] for i in range(N)]
    links = ring_links(N)
    groups: dict = {}
    for li, (i, j) in enumerate(links):
        r = 1.0 if delays == "common" else RATIOS[li % 3]
        Ak = groups.setdefault(r, np.zeros((N * Q, N * Q)))
        bi, bj = slice(i * Q, (i + 1) * Q), slice(j * Q, (j + 1) * Q)
        Ak[bi, bj] += mu * np.eye(Q)
        Ak[bi, bi] -= mu * np.eye(Q)
    groups.setdefault(1.0, np.zeros((N * Q, N * Q)))
    groups[1.0] = groups[1.0] - mu * block_diag(*gcs)
    rs = sorted(groups, reverse=True)
    return DelaySystem(np.kron(np.eye(N), S), [groups[r] for r in rs], ratios=rs,
                       name=f"ring+chords N={N} {kind} {delays}")


def random_dense():
    """The dense random 12-state, 5-delay system of issue 13 (seeded, stable, h* finite)."""
    from lmicoop.delay import DelaySystem

    rng = np.random.default_rng(13)
    n, K = 12, 5
    A0 = rng.standard_normal((n, n)) / np.sqrt(n) - 1.0 * np.eye(n)
    Ad = [0.5 * rng.standard_normal((n, n)) / np.sqrt(n) - 0.3 * np.eye(n) for _ in range(K)]
    return DelaySystem(A0, Ad, ratios=[1.0, 0.8, 0.6, 0.4, 0.2], name="random 12x5")


# ---------------------------------------------------------------------------
# one case (run in a subprocess)
# ---------------------------------------------------------------------------


def run_case(spec: dict) -> dict:
    from lmicoop import delay as dl
    from lmicoop.delay import decouple

    t0 = time.perf_counter()
    out = dict(spec)
    N, kind, path, var = spec.get("N"), spec.get("kind"), spec["path"], spec["variation"]
    method = spec.get("method", "auto")
    if kind == "random":
        sysd = random_dense()
    else:
        sysd = network(N, kind, spec.get("delays", "common"))
    out["states"] = sysd.n
    te = time.perf_counter()
    per = None
    if path == "decoupled":
        dec = decouple.agent_decoupling(sysd, Q)
        exact, per = decouple.decoupled_delay_margin(sysd, Q, decoupling=dec)
    elif spec.get("exact", "dense") == "sparse":
        from lmicoop.delay import spectrum_sparse

        exact = spectrum_sparse.exact_delay_margin_sparse(sysd)
    elif spec.get("exact", "dense") == "none":
        exact = None
    else:
        exact = dl.exact_delay_margin(sysd)
    out["exact"] = exact
    out["exact_s"] = round(time.perf_counter() - te, 2)
    tc = time.perf_counter()
    kw = {"variation": var, "method": method, "rtol": spec.get("rtol", 1e-3)}
    if spec.get("order") is not None:
        kw["order"] = spec["order"]
    if exact is not None and np.isfinite(exact):
        kw["h_max"] = exact
    try:
        if path == "decoupled":
            b = decouple.certify_max_delay_decoupled(sysd, Q, decoupling=dec,
                                                     block_margins=per, **kw)
        elif path == "structured":
            from lmicoop.delay import structured

            b = structured.certify_max_delay_structured(sysd, Q, solver=spec.get("solver",
                                                                                 "SCS"), **kw)
        else:
            b = dl.certify_max_delay(sysd, **kw)
    except Exception as exc:  # report, do not crash the bench
        out["error"] = f"{type(exc).__name__}: {str(exc)[:300]}"
        b = None
    out["certify_s"] = round(time.perf_counter() - tc, 2)
    if b is not None:
        out["certified"] = b.value
        out["method_used"] = b.method + (f" N={b.order}" if b.order not in (None, 0, 1) else "")
        out["points"] = len({s.get("h") for s in b.steps})
        if b.value is not None and exact:
            out["ratio"] = b.value / exact
        if b.certificate is not None:
            tv = time.perf_counter()
            rep = b.certificate.verify(mode="fast")
            out["verify_fast_s"] = round(time.perf_counter() - tv, 2)
            out["verified"] = rep.ok
            out["tamper_fails"] = _tamper_fails(b.certificate)
    out["total_s"] = round(time.perf_counter() - t0, 2)
    out["peak_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    return out


def _tamper_fails(cert) -> bool:
    """Edit A0 (and the first decision matrix), rehash: the fast check must fail."""
    import copy

    from lmicoop.certificate import canonical_hash
    from lmicoop.scale.certificate import STRUCTURED_VERSION, StructuredCertificate
    from lmicoop.verification.numbers import parse_number

    d0 = cert.to_dict()
    fails = []
    for name in ("A0", "P_z" if "P_z" in d0.get("sparse_matrices", {}) else "P"):
        d = copy.deepcopy(d0)
        m = d["matrices"].get(name) or d["sparse_matrices"][name]
        x = parse_number(m["data"][0])
        m["data"][0] = str(x * 3 + 1)
        d["sha256"] = canonical_hash(d)
        if d.get("certificate_version") == STRUCTURED_VERSION:
            c = StructuredCertificate.from_dict(d)
        else:
            from lmicoop.certificate import Certificate

            c = Certificate.from_dict(d)
        fails.append(not c.verify(mode="fast").ok)
    return all(fails)


# ---------------------------------------------------------------------------
# the table
# ---------------------------------------------------------------------------


def cases(quick: bool) -> list[dict]:
    Ns = (3, 5, 10) if quick else (3, 5, 10, 20, 50, 100)
    out = []
    for N in Ns:
        out.append({"name": f"identical N={N} constant decoupled", "N": N,
                    "kind": "identical", "path": "decoupled", "variation": "constant"})
        # fast-varying: Wirtinger + RCC up to N = 20, Jensen + RCC beyond (time)
        meth = "auto" if N <= 20 else "jensen"
        out.append({"name": f"identical N={N} fast decoupled {meth}", "N": N,
                    "kind": "identical", "path": "decoupled", "variation": "fast",
                    "method": meth})
    for N in (3, 5):
        out.append({"name": f"identical N={N} constant monolithic", "N": N,
                    "kind": "identical", "path": "monolithic", "variation": "constant"})
        out.append({"name": f"identical N={N} fast monolithic jensen", "N": N,
                    "kind": "identical", "path": "monolithic", "variation": "fast",
                    "method": "jensen"})
    hNs = (3, 5, 10) if quick else (3, 5, 10, 20, 50)
    for N in hNs:
        exact = "dense" if N <= 5 else "sparse"
        for solver in (("CLARABEL", "SCS") if N == 10 else ("CLARABEL",) if N < 10
                       else ("SCS",)):
            out.append({"name": f"hetero N={N} classes constant structured {solver}", "N": N,
                        "kind": "hetero", "delays": "classes", "path": "structured",
                        "variation": "constant", "method": "jensen", "exact": exact,
                        "rtol": 1e-2, "solver": solver})
        out.append({"name": f"hetero N={N} classes fast structured", "N": N,
                    "kind": "hetero", "delays": "classes", "path": "structured",
                    "variation": "fast", "method": "jensen", "exact": exact, "rtol": 1e-2,
                    "solver": "CLARABEL" if N < 10 else "SCS"})
    for N in (3, 5, 10):
        out.append({"name": f"hetero N={N} classes constant monolithic", "N": N,
                    "kind": "hetero", "delays": "classes", "path": "monolithic",
                    "variation": "constant", "method": "jensen", "rtol": 1e-2,
                    "exact": "dense" if N <= 5 else "sparse"})
    out.append({"name": "random 12x5 jensen", "kind": "random", "path": "monolithic",
                "variation": "constant", "method": "jensen"})
    out.append({"name": "random 12x5 bessel-legendre N=2", "kind": "random",
                "path": "monolithic", "variation": "constant", "method": "bessel-legendre",
                "order": 2})
    return out


def _fmt(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "NO"
    if isinstance(x, float):
        return f"{x:.{nd}g}"
    return str(x)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "--case":
        print(json.dumps(run_case(json.loads(argv[1]))))
        return 0
    quick = "--quick" in argv
    only = argv[argv.index("--only") + 1] if "--only" in argv else None
    out_json = argv[argv.index("--json") + 1] if "--json" in argv else None
    timeout = float(argv[argv.index("--timeout") + 1]) if "--timeout" in argv else 1800.0
    rows = []
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    hdr = ("case", "states", "method", "certified", "exact", "ratio", "certify s", "exact s",
           "verify s", "peak MB", "ok/tamper")
    print(" | ".join(hdr))
    for spec in cases(quick):
        if only and not any(o in spec["name"] for o in only.split(",")):
            continue
        try:
            p = subprocess.run([sys.executable, __file__, "--case", json.dumps(spec)],
                               capture_output=True, text=True, timeout=timeout)
            r = json.loads(p.stdout.strip().splitlines()[-1])
        except subprocess.TimeoutExpired:
            r = {**spec, "error": f"timeout after {timeout:g} s"}
        except (IndexError, json.JSONDecodeError):
            r = {**spec, "error": (p.stderr.strip().splitlines() or ["?"])[-1][:300]}
        rows.append(r)
        print(" | ".join([r["name"], _fmt(r.get("states")), _fmt(r.get("method_used")),
                          _fmt(r.get("certified"), 6), _fmt(r.get("exact"), 6),
                          _fmt(r.get("ratio")), _fmt(r.get("certify_s")),
                          _fmt(r.get("exact_s")), _fmt(r.get("verify_fast_s")),
                          _fmt(r.get("peak_mb")),
                          f"{_fmt(r.get('verified'))}/{_fmt(r.get('tamper_fails'))}"]),
              flush=True)
        if r.get("error"):
            print(f"    error: {r['error']}", flush=True)
    if out_json:
        with open(out_json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
