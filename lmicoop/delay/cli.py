"""Delay commands of the CLI: ``lmicoop delay-margin``, ``certify-delay`` and ``tradeoff``.

The lead's ``lmicoop/cli.py`` registers them with :func:`add_delay_parsers`.
Both read a *delay-system file* (YAML or JSON, read with ``yaml.safe_load`` /
``json.loads`` only)::

    name: Ex1                       # optional
    A0: [[-2, 0], [0, -0.9]]
    Ad: [[[-1, 0], [-1, -1]]]       # list of delayed matrices A_1 .. A_K
    ratios: [1.0]                   # optional, tau_k = r_k h (default all 1)
    h_min: 0                        # optional, lower end of time-varying delays
    variation: constant             # constant | rate | fast   (certify-delay)
    rate: null                      # d with tau' <= d < 1 (variation: rate)
    method: auto                    # auto | jensen | wirtinger | bessel-legendre | frequency-sweep
    order: null                     # Bessel-Legendre order N (default 2)
    h_max: null                     # optional search range (default: exact margin)
    h_lo: null
    rtol: 1.0e-3

Errors are lmicoop errors with one-line messages (the CLI turns them into exit
codes: 2 bad input, 1 an assumption fails, 4 nothing could be certified).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import AssumptionError, DimensionError, InfeasibleError, InputValueError

__all__ = [
    "DELAY_FILE_KEYS",
    "load_delay_file",
    "cmd_delay_margin",
    "cmd_certify_delay",
    "cmd_tradeoff",
    "add_delay_parsers",
]

#: Keys a delay-system file may hold.
DELAY_FILE_KEYS = ("name", "description", "A0", "Ad", "ratios", "h_min", "variation", "rate",
                   "method", "order", "h_max", "h_lo", "rtol")


def load_delay_file(path) -> tuple:
    """Read a delay-system file; returns ``(system, options)``.

    ``options`` holds the certification keys (``variation``, ``rate``,
    ``method``, ``order``, ``h_max``, ``h_lo``, ``rtol``) that are present.

    Raises
    ------
    InputValueError
        Unreadable file, invalid YAML/JSON, unknown or missing keys, bad values.
    DimensionError
        Matrices of the wrong shape.
    """
    from ..model.files import read_mapping, reject_unknown
    from .systems import DelaySystem

    path = Path(path)
    data = read_mapping(path, what="delay file", hint="with keys A0, Ad, ...")
    reject_unknown(data, DELAY_FILE_KEYS, "the top level", str(path))
    for key in ("A0", "Ad"):
        if data.get(key) is None:
            raise InputValueError(f"{path}: missing key {key!r}")
    name = data.get("name") or path.stem
    if not isinstance(name, str):
        raise InputValueError(f"{path}: name must be a string")
    Ad = data["Ad"]
    if not isinstance(Ad, list) or not Ad:
        raise InputValueError(f"{path}: Ad must be a non-empty list of matrices [A1, ..., AK]")
    try:
        system = DelaySystem(data["A0"], Ad, ratios=data.get("ratios"),
                             h_min=0.0 if data.get("h_min") is None else data["h_min"],
                             name=name)
    except (InputValueError, DimensionError) as exc:
        raise type(exc)(f"{path}: {exc}") from None
    opts = {k: data[k] for k in ("variation", "rate", "method", "order", "h_max", "h_lo", "rtol")
            if data.get(k) is not None}
    return system, opts


def _fmt(x) -> str:
    import math

    if x is None:
        return "none"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return f"{x:.6g}"


def cmd_delay_margin(args) -> int:
    """``lmicoop delay-margin FILE [--h-max H] [--json]``: exact constant-delay analysis.

    Prints the exact delay margin (first loss of stability along ``tau_k = r_k h``),
    the stability windows up to ``--h-max`` and the rightmost root at the margin.
    A system unstable without delay is an :class:`AssumptionError` (exit 1).
    """
    import numpy as np

    from .spectrum import exact_delay_margin, stability_windows

    system, _opts = load_delay_file(args.file)
    ev = np.linalg.eigvals(system.delay_free_matrix())
    if not float(np.max(ev.real)) < 0:
        raise AssumptionError(
            f"{args.file}: the delay-free system A0 + sum_k A_k is not Hurwitz (spectral "
            f"abscissa {float(np.max(ev.real)):.6g}): there is no delay margin")
    hstar = exact_delay_margin(system)
    h_max = args.h_max
    if h_max is None:
        h_max = 2.0 * hstar if np.isfinite(hstar) and hstar > 0 else 10.0
    windows = stability_windows(system, h_max)
    out = {"file": str(args.file), "system": system.name, "n": system.n, "K": system.K,
           "ratios": list(system.ratios), "exact_delay_margin": hstar,
           "stability_windows": [list(w) for w in windows], "h_max": h_max}
    if getattr(args, "json", False):
        print(json.dumps({k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                          for k, v in out.items()}, indent=1))
    else:
        print(f"{system.name}: n = {system.n}, K = {system.K}, ratios {list(system.ratios)}")
        print(f"exact delay margin h* = {_fmt(hstar)} (constant delays tau_k = r_k h)")
        print("stable windows for h in [0, " + _fmt(h_max) + "]: "
              + (", ".join(f"[{_fmt(a)}, {_fmt(b)})" for a, b in windows) or "none"))
    return 0


def cmd_certify_delay(args) -> int:
    """``lmicoop certify-delay FILE [--out CERT.json] [--method ...] ...``.

    Certifies the largest delay scale ``h`` with a Lyapunov–Krasovskii LMI
    (:func:`lmicoop.delay.certify_max_delay`), writes the verified certificate
    to ``--out`` and prints the bound next to the exact constant-delay margin.
    Command-line options override the file's keys.
    """
    import numpy as np

    from .search import certify_max_delay
    from .spectrum import exact_delay_margin

    system, opts = load_delay_file(args.file)
    for key in ("variation", "rate", "method", "order", "h_max", "h_lo", "rtol"):
        val = getattr(args, key, None)
        if val is not None:
            opts[key] = val
    if opts.get("variation", "constant") == "constant" and "rate" in opts:
        raise InputValueError(f"{args.file}: rate is only used with variation: rate")
    bound = certify_max_delay(system, **opts)
    try:
        hstar = exact_delay_margin(system)
    except (InputValueError, DimensionError):
        hstar = float("nan")
    if not bound.certified:
        raise InfeasibleError(
            f"{system.name}: no delay scale could be certified with {bound.method} "
            f"({bound.variation} delays) in [{_fmt(bound.bracket[0])}, ...]; try another method")
    out = Path(args.out)
    bound.certificate.save(out)
    ratio = bound.value / hstar if np.isfinite(hstar) and hstar > 0 else None
    order = f" N={bound.order}" if bound.method == "bessel-legendre" else ""
    rate = f", d = {bound.rate:g}" if bound.rate is not None else ""
    print(f"{system.name}: certified h = {bound.value:.6g} ({bound.method}{order}, "
          f"{bound.variation} delays{rate}; bracket [{bound.bracket[0]:.6g}, "
          f"{bound.bracket[1]:.6g}], {len(bound.steps)} points, {bound.time_s:.1f} s)")
    print(f"exact constant-delay margin {_fmt(hstar)}"
          + (f", ratio {ratio:.4f}" if ratio is not None else ""))
    print(f"certificate written to {out} (verified; re-check with: lmicoop verify {out})")
    return 0


def cmd_tradeoff(args) -> int:
    """``lmicoop tradeoff FILE --out DIR``: the certified decay-delay fronts of a
    ``delay-network`` file (:func:`lmicoop.delay.tradeoff.tradeoff_from_file`), written as
    ``DIR/tradeoff.csv``, ``DIR/tradeoff.png`` and one certificate per certified point in
    ``DIR/certificates/``; prints the fronts and one summary line."""
    from .tradeoff import tradeoff_from_file

    opts = {k: getattr(args, k) for k in ("hs", "alphas", "mus")
            if getattr(args, k) is not None}
    front = tradeoff_from_file(args.file, **opts)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = front.write_csv(out / "tradeoff.csv")
    png = out / "tradeoff.png"
    front.plot(png)
    cdir = out / "certificates"
    cdir.mkdir(exist_ok=True)
    n = 0
    for front_name, rows in (("decay", front.decay_rows), ("rate", front.rate_rows)):
        for r in rows:
            for k, cert in enumerate(r["certificates"]):
                cert.save(cdir / f"{front_name}_{r['gains']}_{r['grid']:.4g}_{k}.json")
                n += 1
    print(front.summary())
    tg = front.target()
    held = sum(t[3] for t in tg)
    print(f"{front.name}: fronts at {len(front.hs)} delays and {len(front.alphas)} rates in "
          f"{front.time_s:.0f} s; target (designed certified decay >= thesis exact) holds at "
          f"{held}/{len(tg)} delays; wrote {csv_path}, {png} and {n} certificates in {cdir}")
    return 0


def _floats(x: str) -> tuple:
    import argparse

    try:
        return tuple(float(v) for v in x.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of numbers: {x!r}") \
            from None


def _rate(x: str) -> float:
    try:
        return float(x)
    except ValueError:
        import argparse

        raise argparse.ArgumentTypeError(f"not a number: {x!r}") from None


def add_delay_parsers(subparsers) -> None:
    """Register ``delay-margin`` and ``certify-delay`` on an argparse ``subparsers`` object."""
    m = subparsers.add_parser(
        "delay-margin", help="exact delay margin and stability windows of a delay-system file")
    m.add_argument("file", help="YAML/JSON delay-system file (A0, Ad, ratios, ...)")
    m.add_argument("--h-max", type=_rate, default=None, dest="h_max",
                   help="range of the stability windows (default 2 x the margin)")
    m.add_argument("--json", action="store_true", help="print the result as JSON (default: text)")
    m.set_defaults(func=cmd_delay_margin)
    c = subparsers.add_parser(
        "certify-delay", help="certify the largest delay with an LK LMI and write the certificate")
    c.add_argument("file", help="YAML/JSON delay-system file (A0, Ad, ratios, variation, ...)")
    c.add_argument("--out", default="delay_certificate.json",
                   help="certificate path (default: delay_certificate.json)")
    c.add_argument("--variation", choices=["constant", "rate", "fast"], default=None,
                   help="delay variation (default: the file's variation, else constant)")
    c.add_argument("--rate", type=_rate, default=None,
                   help="d with tau' <= d < 1, for --variation rate (default: the file's rate)")
    c.add_argument("--method", choices=["auto", "jensen", "wirtinger", "bessel-legendre",
                                        "frequency-sweep"],
                   default=None, help="LK inequality (default: the file's method, else auto)")
    c.add_argument("--order", type=int, default=None,
                   help="Bessel-Legendre order N (default: the file's order, else 2)")
    c.add_argument("--h-max", type=_rate, default=None, dest="h_max",
                   help="upper end of the search (default: the file's h_max, else the exact "
                        "margin)")
    c.add_argument("--h-lo", type=_rate, default=None, dest="h_lo",
                   help="lower end of the search (default: the file's h_lo, else automatic)")
    c.add_argument("--rtol", type=_rate, default=None,
                   help="relative bracket width that stops the search (default: the file's "
                        "rtol, else 1e-3)")
    c.set_defaults(func=cmd_certify_delay)
    t = subparsers.add_parser(
        "tradeoff", help="certified decay-delay fronts of a delay-network file, designed vs "
                         "thesis gains (CSV, PNG, certificates)")
    t.add_argument("file", help="delay-network problem file (e.g. examples/ch7.yaml)")
    t.add_argument("--out", default="out/tradeoff",
                   help="output folder (default: out/tradeoff)")
    t.add_argument("--hs", type=_floats, default=None,
                   help="delay grid, comma-separated (default: 4 points up to 1.5 x the "
                        "thesis gains' exact margin)")
    t.add_argument("--alphas", type=_floats, default=None,
                   help="decay-rate grid, comma-separated (default: 1/4, 1/2, 3/4 of the "
                        "thesis gains' delay-free decay rate)")
    t.add_argument("--mus", type=_floats, default=None,
                   help="gains mu the design may choose, comma-separated (default: 1, 2 and 4 "
                        "times the thesis's mu; the thesis's mu alone: the same gain)")
    t.set_defaults(func=cmd_tradeoff)
