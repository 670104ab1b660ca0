"""``pvr-gym leaderboard validate | submit | verify | audit | recheck | build | paper``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._common import SEED, bounded, folder, say


def _lb_validate(args: argparse.Namespace) -> None:
    from pvr_gym.board.leaderboard import SubmissionError, validate

    bad = 0
    for path in args.files:
        problems = validate(path)
        if problems:
            bad += 1
            print(SubmissionError(path, problems), file=sys.stderr)
        else:
            print(f"{path}: valid")
    if bad:
        raise ValueError(f"{bad} of {len(args.files)} submission(s) refused")


def _nonce(text: str) -> str:
    if len(text) != 32 or any(c not in "0123456789abcdef" for c in text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a nonce: 32 lowercase hex digits, as verify prints")
    return text


def _board(args: argparse.Namespace) -> Path | None:
    """``--board DIR``: a board folder of one's own (``submissions/``, ``verifications/``, the built pages)."""
    if args.board is None:
        return None
    root = Path(args.board)
    if root.exists() and not root.is_dir():
        raise ValueError(f"--board {args.board}: not a folder")
    return root


def _lb_submit(args: argparse.Namespace) -> None:
    from pvr_gym.board.leaderboard import submit

    print(f"submitted: {submit(args.file, root=_board(args))}; now run `pvr-gym leaderboard build`")


def _lb_verify(args: argparse.Namespace) -> int:
    from pvr_gym.board.verify import EXIT_CODES, VerificationRefused, record, verify

    if args.seed is not None and args.nonce is not None:
        raise ValueError("give --nonce (repeat a record's or an audit's draw) or --seed (a raw draw), not both")
    try:
        v = verify(
            args.file,
            jobs=args.jobs,
            episodes=args.episodes,
            seed=args.seed,
            nonce=args.nonce,
            workdir=args.workdir,
            progress=say,
        )
    except VerificationRefused as exc:
        print(f"pvr-gym: cannot verify: {exc}", file=sys.stderr)
        return 2
    print(v.format())
    if not v.fresh:
        print("not recorded: a given --seed or --nonce repeats a draw; a record the board counts draws a fresh nonce")
    elif not args.no_record:
        print(f"recorded in {record(v, root=_board(args))}; run `pvr-gym leaderboard build` to show it on the board")
    return EXIT_CODES[v.verdict]


def _audit(args: argparse.Namespace) -> int:
    """A fresh draw of every verified submission; 1 if any is refuted or cannot be rerun here."""
    from pvr_gym.board.verify import audit

    results = audit(root=_board(args), jobs=args.jobs, episodes=args.episodes, workdir=args.workdir, progress=say)
    for a in results:
        print(a.format())
    bad = [a for a in results if not a.passed]
    print(f"audit: {len(results) - len(bad)} of {len(results)} verified submission(s) stand on a fresh draw")
    if bad:
        print(
            "pvr-gym: a verified submission that a fresh draw refutes (or that this machine cannot rerun) cannot "
            "land: see the episodes above",
            file=sys.stderr,
        )
        return 1
    return 0


def _recheck(args: argparse.Namespace) -> int:
    """Rerun every submission's latest verification from its seed; 1 if any contradicts its record or
    cannot be rerun here."""
    from pvr_gym.board.verify import recheck

    results = recheck(root=_board(args), workdir=args.workdir, progress=say)
    for r in results:
        print(r.format())
    bad = [r for r in results if not r.agrees]
    print(f"recheck: {len(results) - len(bad)} of {len(results)} verification record(s) reproduced by a rerun here")
    if bad:
        print(
            "pvr-gym: a verification record the rerun contradicts (or that this machine cannot rerun) cannot "
            "land: rerun `pvr-gym leaderboard verify` and commit what it writes",
            file=sys.stderr,
        )
        return 1
    return 0


def _lb_build(args: argparse.Namespace) -> int:
    from pvr_gym.board.leaderboard import build

    if args.recheck:
        if not args.check:
            raise ValueError("--recheck goes with --check (it checks the records; it writes nothing)")
        if _recheck(args):
            return 1
    for path in build(root=_board(args), check=args.check):
        print(f"{'up to date' if args.check else 'wrote'}: {path}")
    return 0


def _paper(args: argparse.Namespace) -> int:
    from pvr_gym.board.paper import build_paper

    for path in build_paper(root=_board(args), check=args.check):
        print(f"{'up to date' if args.check else 'wrote'}: {path}")
    return 0


BOARD_HELP = "board folder (default: the checkout's leaderboard/): submissions/, verifications/, the built pages"


def register(sub) -> None:
    """Add this group's commands to the ``pvr-gym`` subparsers."""
    lb = sub.add_parser("leaderboard", help="validate, submit and build the leaderboard")
    lb_sub = lb.add_subparsers(dest="lb_command", required=True)
    v = lb_sub.add_parser("validate", help="schema, recomputed aggregates, protocol coverage, provenance")
    v.add_argument("files", nargs="+")
    v.set_defaults(func=_lb_validate)
    sbm = lb_sub.add_parser("submit", help="validate and copy into leaderboard/submissions/")
    sbm.add_argument("file")
    sbm.add_argument("--board", type=folder, default=None, help=BOARD_HELP)
    sbm.set_defaults(func=_lb_submit)
    ver = lb_sub.add_parser(
        "verify",
        help="rerun a random sample of a submission's jobs and episodes and compare (exit 0 identical, "
        "3 within tolerance, 1 refuted, 2 cannot verify)",
    )
    ver.add_argument("file", help="a submission (leaderboard/submissions/*.json or a summary.json)")
    ver.add_argument(
        "--jobs", type=bounded(int, 1, 10_000), default=1, help="(task, method, seed) jobs to draw (default 1)"
    )
    ver.add_argument(
        "--episodes",
        type=bounded(int, 1, 10_000),
        default=4,
        help="episode seeds per drawn job, in every condition (default 4)",
    )
    ver.add_argument(
        "--nonce",
        type=_nonce,
        default=None,
        help="repeat the draw of a record or an audit (its printed nonce); not recorded",
    )
    ver.add_argument("--seed", type=SEED, default=None, help="repeat a raw draw from this seed; not recorded")
    ver.add_argument(
        "--workdir", type=folder, default=None, help="results folder of the rerun (default $PVR_GYM_HOME/verify/...)"
    )
    ver.add_argument("--board", type=folder, default=None, help=BOARD_HELP)
    ver.add_argument("--no-record", action="store_true", help="do not add the outcome to leaderboard/verifications/")
    ver.set_defaults(func=_lb_verify)
    b = lb_sub.add_parser("build", help="write leaderboard/README.md, forest.svg and the generated page index.html")
    b.add_argument("--check", action="store_true", help="only check that the built board is up to date")
    b.add_argument("--board", type=folder, default=None, help=BOARD_HELP)
    b.add_argument(
        "--recheck",
        action="store_true",
        help="with --check: first rerun every submission's latest verification from its recorded draw and "
        "fail if a rerun contradicts its record (exactly on the record's machine kind, on the same side elsewhere; "
        "a few minutes per record on 2 cores)",
    )
    b.add_argument(
        "--workdir", default=None, help="with --recheck: where the reruns go (default $PVR_GYM_HOME/recheck)"
    )
    b.set_defaults(func=_lb_build)
    pp = lb_sub.add_parser(
        "paper",
        help="write docs/paper.md (and the README's lines on it): each of the paper's claims beside the board's rows, with verdicts",
    )
    pp.add_argument("--check", action="store_true", help="only check that docs/paper.md is up to date")
    pp.add_argument("--board", type=folder, default=None, help=BOARD_HELP)
    pp.set_defaults(func=_paper)
    rc = lb_sub.add_parser(
        "recheck",
        help="rerun every submission's latest verification from its recorded draw and compare with the record",
    )
    rc.add_argument("--board", type=folder, default=None, help=BOARD_HELP)
    rc.add_argument("--workdir", type=folder, default=None, help="where the reruns go (default $PVR_GYM_HOME/recheck)")
    rc.set_defaults(func=_recheck)
    au = lb_sub.add_parser(
        "audit",
        help="rerun a fresh draw (a nonce drawn now) of every verified submission: what CI runs at every landing",
    )
    au.add_argument("--jobs", type=bounded(int, 1, 10_000), default=1, help="jobs per submission (default 1)")
    au.add_argument("--episodes", type=bounded(int, 1, 10_000), default=4, help="episode seeds per job (default 4)")
    au.add_argument("--board", type=folder, default=None, help=BOARD_HELP)
    au.add_argument("--workdir", type=folder, default=None, help="where the reruns go (default $PVR_GYM_HOME/audit)")
    au.set_defaults(func=_audit)
