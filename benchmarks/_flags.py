"""The synthesis EM's settings a benchmark may override (as ``avmap synthesize`` / ``avmap
stream`` do with --max-iter and --tol)."""
import dataclasses


def add_flags(ap) -> None:
    ap.add_argument("--max-iter", type=int, help="EM iterations per window at most "
                    "(default: the model set's synthesis.max_iter)")
    ap.add_argument("--tol", type=float, help="EM tolerance, standardised units "
                    "(default: the model set's synthesis.tol)")


def settings(ms, args):
    """The model set's synthesis settings with the flags given overriding."""
    given = {"max_iter": args.max_iter, "tol": args.tol}
    return dataclasses.replace(ms.synthesis, **{k: v for k, v in given.items() if v is not None})
