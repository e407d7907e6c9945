"""``lmicoop`` command line: a thin layer over the public API.

Exit codes
----------
0  success (all claims hold / all assumptions hold)
1  a certificate claim fails (named) or an assumption fails (also: given gains fail a claim)
2  unreadable or invalid input (file, JSON/YAML, schema, shapes, values)
3  certificate content edited after writing (sha256 mismatch) although its claims hold
4  design failed (infeasible LMI, solver failure, certificate does not verify)
5  verification could not be carried out (size/time guard, or a claim this mode cannot
   decide: printed as UNDECIDED, e.g. the exact equalities of ``switching-nonconvergence``
   under ``--fast``)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import errors

EXIT_OK, EXIT_FAIL, EXIT_INVALID, EXIT_TAMPERED, EXIT_DESIGN, EXIT_UNVERIFIABLE = 0, 1, 2, 3, 4, 5


def _err(msg: str) -> None:
    print(f"lmicoop: error: {msg}", file=sys.stderr)


def _load_problem(path: str):
    from .model.io import load_problem_file

    return load_problem_file(path)


def cmd_check(args) -> int:
    from .corp.checks import check

    pf = _load_problem(args.problem)
    rep = check(pf.problem, feedback=args.feedback)
    if args.json:
        print(json.dumps(rep.to_dict(), indent=1))
    else:
        print(rep)
    return EXIT_OK if rep.ok else EXIT_FAIL


def _design_from_file(pf, feedback: str, use_thesis: bool):
    from .corp.design import design_corp

    opts = dict(pf.design)
    opts.pop("feedback", None)
    gains = pf.gains
    if use_thesis:
        if "thesis_gains" not in pf.raw:
            raise errors.InputValueError("this problem file has no 'thesis_gains'")
        gains = pf.raw["thesis_gains"]
    if gains:
        g = dict(gains)
        if feedback == "state":
            g.pop("H", None)
        opts["gains"] = g
    return design_corp(pf.problem, feedback=feedback, **opts)


def _print_gains(design) -> None:
    import numpy as np

    with np.printoptions(precision=4, suppress=True, linewidth=120):
        for i, g in enumerate(design.gains, start=1):
            parts = [f"K1={np.round(g['K1'], 4).tolist()}", f"K2={np.round(g['K2'], 4).tolist()}"]
            if g["G"].size:
                parts.append(f"G={np.round(g['G'], 4).tolist()}")
            if g.get("H") is not None:
                parts.append(f"H={np.round(g['H'], 4).tolist()}")
            print(f"  agent {i}: " + ", ".join(parts))


def cmd_design(args) -> int:
    pf = _load_problem(args.problem)
    feedback = args.feedback or pf.design.get("feedback", "state")
    design = _design_from_file(pf, feedback, args.use_thesis_gains)
    out = Path(args.out)
    design.certificate.save(out)
    print(f"designed {feedback} feedback for {pf.problem.name}: certified decay rate "
          f"{design.decay_rate:.4g}, kappa {design.kappa:.4g}")
    _print_gains(design)
    from .verify import verify_file

    rep = verify_file(out, mode=design.verification.mode)  # the file, as `verify` reads it
    print(rep.summary())
    print(f"certificate written to {out}")
    return EXIT_OK if rep.ok else EXIT_DESIGN


def cmd_verify(args) -> int:
    from .scale import load_certificate  # reads the standard and the structured format

    mode = "exact" if args.exact else "fast" if args.fast else "auto"
    cert = load_certificate(args.certificate)
    rep = cert.verify(mode=mode)
    if args.json:
        print(json.dumps(rep.to_dict(), indent=1))
    else:
        print(rep.summary())
    if rep.verdict == "undecided":  # nothing refuted, but this mode cannot decide a claim
        return EXIT_UNVERIFIABLE
    return rep.exit_code


def cmd_simulate(args) -> int:
    from .certificate import Certificate
    from .corp.simulate import simulate
    from .plots import plot_error_envelope, plot_regulated_errors

    cert = Certificate.load(args.certificate)
    rep = cert.verify(mode="auto")
    if not rep.ok:
        _err(f"{args.certificate} does not verify ({', '.join(rep.failed) or 'hash mismatch'}); "
             "refusing to simulate an unverified certificate")
        return rep.exit_code
    if args.plot:  # fail before simulating when the plot cannot be written
        p = Path(args.plot)
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise errors.InputValueError(
                f"cannot create the folder {p.parent} for --plot: {exc.strerror}") from None
    traj = simulate(cert, t_final=args.t_final, dt=args.dt)
    print(f"simulated {args.t_final:g} s: {traj.check}")
    if args.plot:
        plot_error_envelope(traj, p)
        plot_regulated_errors(traj, p.with_name(p.stem + "_errors" + p.suffix))
        print(f"plots written to {p} and {p.with_name(p.stem + '_errors' + p.suffix)}")
    return EXIT_OK if traj.check.ok else EXIT_FAIL


#: built-in examples: name -> (module, runner function)
EXAMPLES = {
    "ch2": ("lmicoop.corp.thesis", "run_ch2_example"),
    "ch3": ("lmicoop.robust.thesis", "run_ch3_example"),
    "ch4": ("lmicoop.switching.thesis", "run_ch4_example"),
    "ch5": ("lmicoop.switching.thesis", "run_ch5_example"),
    "ch6": ("lmicoop.delay.thesis", "run_ch6_example"),
    "ch7": ("lmicoop.delay.thesis", "run_ch7_example"),
    "ch8": ("lmicoop.microgrid.thesis", "run_ch8_example"),
}


def cmd_example(args) -> int:
    import importlib

    if args.name not in EXAMPLES:
        raise errors.InputValueError(
            f"unknown example {args.name!r}; available: {', '.join(sorted(EXAMPLES))}")
    mod, fn = EXAMPLES[args.name]
    runner = getattr(importlib.import_module(mod), fn)
    out = Path(args.out or f"out/{args.name}")
    # each example has its own default horizon (e.g. 100 s for the microgrid)
    ok = runner(out) if args.t_final is None else runner(out, t_final=args.t_final)
    return EXIT_OK if ok else EXIT_FAIL


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lmicoop",
        description="Certified LMI designs for cooperative output regulation (CORP).",
        epilog="examples:\n  lmicoop example ch2 --out out/ch2\n  lmicoop example ch3\n"
               "  lmicoop verify out/ch2/ch2_state.json --exact\n"
               "  lmicoop design examples/ch2.yaml --feedback output --out cert.json\n\n"
               "exit codes:\n"
               "  0  success\n"
               "  1  a claim (named) or an assumption fails\n"
               "  2  unreadable or invalid input\n"
               "  3  certificate edited after writing (sha256 mismatch) although its claims "
               "hold\n"
               "  4  design failed (infeasible problem, solver failure)\n"
               "  5  verification could not be carried out (undecided claim, size/time guard)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from . import __version__

    p.add_argument("--version", action="version", version=f"lmicoop {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("check", help="check the thesis's assumptions for a problem file")
    c.add_argument("problem")
    c.add_argument("--feedback", choices=["state", "output"], default="state",
                   help="state (2.8) or output feedback (2.23); default: state")
    c.add_argument("--json", action="store_true", help="print the report as JSON")
    c.set_defaults(func=cmd_check)
    d = sub.add_parser("design", help="design gains and write a verified certificate")
    d.add_argument("problem")
    d.add_argument("--feedback", choices=["state", "output"], default=None,
                   help="default: the problem file's feedback key, else state")
    d.add_argument("--out", default="certificate.json",
                   help="certificate path (default: certificate.json)")
    d.add_argument("--use-thesis-gains", action="store_true",
                   help="check the gains printed in the thesis (problem key thesis_gains)")
    d.set_defaults(func=cmd_design)
    v = sub.add_parser("verify", help="re-check a certificate without any solver")
    v.add_argument("certificate")
    g = v.add_mutually_exclusive_group()
    g.add_argument("--exact", action="store_true", help="exact rational arithmetic")
    g.add_argument("--fast", action="store_true", help="rigorous floating point (Rump)")
    v.add_argument("--json", action="store_true", help="print the report as JSON")
    v.set_defaults(func=cmd_verify)
    s = sub.add_parser("simulate", help="simulate a certificate's closed loop against its envelope")
    s.add_argument("certificate")
    s.add_argument("--t-final", type=float, default=40.0, help="horizon in s (default 40)")
    s.add_argument("--dt", type=float, default=0.01, help="output step in s (default 0.01)")
    s.add_argument("--plot", default=None, help="PNG path for |e(t)| and the envelope")
    s.set_defaults(func=cmd_simulate)
    e = sub.add_parser("example", help="run a built-in thesis example end to end")
    e.add_argument("name", choices=sorted(EXAMPLES))
    e.add_argument("--out", default=None, help="output folder (default out/NAME)")
    e.add_argument("--t-final", type=float, default=None,
                   help="simulated horizon in s (default: the example's own)")
    e.set_defaults(func=cmd_example)
    sub.add_parser("sweep", help="run a parameter sweep (lmicoop sweep SPEC --help)",
                   add_help=False)
    from .delay.cli import add_delay_parsers  # delay-margin, certify-delay (thesis ch. 6-7)

    add_delay_parsers(sub)
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["sweep"]:  # `lmicoop sweep SPEC ...` has its own parser (lmicoop.scale.sweep)
        from .scale.sweep import cli_main

        return cli_main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except errors.CertificateFormatError as exc:
        _err(str(exc))
        return EXIT_INVALID
    except errors.ClaimError as exc:  # the user's own data (e.g. given gains) fail a claim
        _err(str(exc))
        return EXIT_FAIL
    except (errors.InfeasibleError, errors.SolverError, errors.CertificateError) as exc:
        _err(str(exc))
        return EXIT_DESIGN
    except errors.AssumptionError as exc:
        _err(str(exc))
        return EXIT_FAIL
    except errors.VerificationError as exc:
        _err(str(exc))
        return EXIT_UNVERIFIABLE
    except (errors.InputValueError, errors.DimensionError, errors.LmicoopError) as exc:
        _err(str(exc))
        return EXIT_INVALID


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
