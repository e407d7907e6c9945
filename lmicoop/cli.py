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


def _load(path: str):
    """``(problem object, kind module)`` of a problem file of any kind."""
    from .model.io import load_problem
    from .model.kinds import kind_module

    pf = load_problem(path)
    return pf, kind_module(pf.kind)


def _accepts(fn, name: str) -> bool:
    import inspect

    return name in inspect.signature(fn).parameters


def cmd_check(args) -> int:
    pf, mod = _load(args.problem)
    opts = {"feedback": args.feedback} if args.feedback and _accepts(mod.check, "feedback") \
        else {}
    rep = mod.check(pf, **opts)
    if args.json:
        print(json.dumps(rep.to_dict(), indent=1))
    else:
        print(rep)
    return EXIT_OK if rep.ok else EXIT_FAIL


def cmd_design(args) -> int:
    from .progress import Progress
    from .verify import verify_file

    pf, mod = _load(args.problem)
    opts = {}
    if args.feedback:
        opts["feedback"] = args.feedback
    if args.use_thesis_gains:
        opts["use_thesis_gains"] = True
    for key in opts:
        if not _accepts(mod.design, key):
            raise errors.InputValueError(f"--{key.replace('_', '-')} does not apply to a "
                                         f"problem of kind {pf.kind!r}")
    prog = Progress(f"design {Path(args.problem).name}")
    if _accepts(mod.design, "progress"):
        opts["progress"] = prog
    result = mod.design(pf, **opts)
    out = Path(args.out or "certificate.json")
    result.certificate.save(out)
    describe = getattr(mod, "describe", None)
    print(describe(pf, result) if describe else result.summary())
    ver = getattr(result, "verification", None)
    prog.step(f"re-verifying {out} from the file")
    rep = verify_file(out, mode=getattr(ver, "mode", "auto"))  # the file, as `verify` reads it
    print(rep.summary())
    where = "" if args.out else " (no --out given: the default path)"
    print(f"certificate written to {out.resolve() if not args.out else out}{where}")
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
    from .model.kinds import kind_for_certificate, kind_module

    cert = Certificate.load(args.certificate)
    mod = kind_module(kind_for_certificate(cert.kind))  # before verifying: fail fast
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
    ok, message = mod.simulate(cert, t_final=args.t_final, dt=args.dt, plot=args.plot)
    print(message)
    return EXIT_OK if ok else EXIT_FAIL


#: built-in examples: name -> (module, runner function, what it shows)
EXAMPLES = {
    "ch2": ("lmicoop.corp.thesis", "run_ch2_example", "Example 2.6, static digraph"),
    "ch3": ("lmicoop.robust.thesis", "run_ch3_example", "Example 3.6, robust internal model"),
    "ch4": ("lmicoop.switching.thesis", "run_ch4_example", "Example 4.5, periodic switching"),
    "ch5": ("lmicoop.switching.thesis", "run_ch5_example", "Section 5, networked motors"),
    "ch6": ("lmicoop.delay.thesis", "run_ch6_example", "Example 6.5, predictor observers"),
    "ch7": ("lmicoop.delay.thesis", "run_ch7_example", "Example 7.4, time-varying delays"),
    "ch8": ("lmicoop.microgrid.thesis", "run_ch8_example", "Section 8.4, microgrid latency"),
}


def cmd_example(args) -> int:
    import importlib
    import time

    if args.name not in EXAMPLES:
        raise errors.InputValueError(
            f"unknown example {args.name!r}; available: {', '.join(sorted(EXAMPLES))}")
    mod, fn, title = EXAMPLES[args.name]
    runner = getattr(importlib.import_module(mod), fn)
    out = Path(args.out or f"out/{args.name}")
    t0, wall0 = time.perf_counter(), time.time()
    # each example has its own default horizon (e.g. 100 s for the microgrid)
    ok = runner(out) if args.t_final is None else runner(out, t_final=args.t_final)
    n = sum(1 for f in out.glob("*.json") if f.stat().st_mtime >= wall0 - 1)  # this run's
    print(f"{args.name}: {title}: {n} certificate(s) written to {out} and verified by the run; "
          f"{'ok' if ok else 'FAILED'} ({time.perf_counter() - t0:.0f} s)")
    return EXIT_OK if ok else EXIT_FAIL


def build_parser() -> argparse.ArgumentParser:
    from .model.kinds import KINDS

    p = argparse.ArgumentParser(
        prog="lmicoop",
        description="Certified LMI designs for cooperative output regulation (CORP).",
        epilog="problem kinds (the 'kind:' key of a problem file, default corp; "
               "docs/problem-files.md):\n  " + ", ".join(KINDS) + "\n\n"
               "examples:\n  lmicoop example ch2 --out out/ch2\n  lmicoop example ch3\n"
               "  lmicoop verify out/ch2/ch2_state.json --exact\n"
               "  lmicoop design examples/ch2.yaml --feedback output --out cert.json\n"
               "  lmicoop design examples/ch4.yaml --out ch4.json && lmicoop simulate ch4.json\n"
               "\nexit codes:\n"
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
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines on stderr (also LMICOOP_QUIET=1); default: a line "
                        "per step with the elapsed time for anything that runs long")
    sub = p.add_subparsers(dest="command", required=True)
    kinds = "any kind (" + ", ".join(KINDS) + ")"
    c = sub.add_parser("check", help=f"check the thesis's assumptions for a problem file of "
                                     f"{kinds}")
    c.add_argument("problem", help="problem file (YAML or JSON)")
    c.add_argument("--feedback", choices=["state", "output"], default=None,
                   help="state (2.8) or output feedback (2.23); default: the file's "
                        "design.feedback, else state")
    c.add_argument("--json", action="store_true", help="print the report as JSON (default: text)")
    c.set_defaults(func=cmd_check)
    d = sub.add_parser("design", help=f"design and write a verified certificate for {kinds}")
    d.add_argument("problem", help="problem file (YAML or JSON)")
    d.add_argument("--feedback", choices=["state", "output"], default=None,
                   help="default: the file's design.feedback, else state (kinds corp, robust, "
                        "switching)")
    d.add_argument("--out", default=None,
                   help="certificate path (default: certificate.json in the current folder; "
                        "the path written is printed)")
    d.add_argument("--use-thesis-gains", action="store_true",
                   help="check the gains printed in the thesis (the file's thesis_gains) "
                        "instead of designing; default: off")
    d.set_defaults(func=cmd_design)
    v = sub.add_parser("verify", help="re-check a certificate without any solver")
    v.add_argument("certificate", help="certificate JSON file")
    g = v.add_mutually_exclusive_group()
    g.add_argument("--exact", action="store_true",
                   help="exact rational arithmetic (default: auto, exact where affordable)")
    g.add_argument("--fast", action="store_true",
                   help="rigorous floating point (Rump) (default: auto)")
    v.add_argument("--json", action="store_true", help="print the report as JSON (default: text)")
    v.set_defaults(func=cmd_verify)
    s = sub.add_parser("simulate", help="simulate a certificate's system (any kind) against "
                                        "its claims")
    s.add_argument("certificate", help="certificate JSON file (verified before simulating)")
    s.add_argument("--t-final", type=float, default=None,
                   help="horizon in s (default: the kind's own: corp 40, robust until the "
                        "transient decays, switching min(3/alpha, 100 T), microgrid 100)")
    s.add_argument("--dt", type=float, default=None,
                   help="output step in s (default: the kind's own: 0.01, switching T/50)")
    s.add_argument("--plot", default=None, help="PNG path for the plot (default: no plot)")
    s.set_defaults(func=cmd_simulate)
    e = sub.add_parser("example", help="run a built-in thesis example end to end")
    e.add_argument("name", choices=sorted(EXAMPLES),
                   help="; ".join(f"{k}: {v[2]}" for k, v in EXAMPLES.items()))
    e.add_argument("--out", default=None, help="output folder (default: out/NAME)")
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
    from . import progress

    if args.quiet:
        progress.set_quiet(True)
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
    finally:
        if args.quiet:
            progress.set_quiet(None)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
