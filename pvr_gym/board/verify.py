"""``pvr-gym leaderboard verify`` and ``audit``: rerun a random sample of a submission's jobs and episodes.

A submission's records are self-reported; validation only checks that they are complete and that the
aggregates follow from them. Verification checks the records themselves. It draws ``jobs`` (task,
method, seed) jobs and ``episodes`` of each drawn job's episode seeds (the same ones in every condition)
from a seed nobody chooses: :func:`~pvr_gym.board.verification_record.derive_seed` of the submission's
canonical content hash and a fresh nonce (printed, so anyone can repeat the draw). It reruns them from
the submission's provenance through the library path ``pvr-gym bench`` uses (demos, features,
training, evaluation; caches reused), and compares episode by episode:

* ``identical``: every drawn episode has the submitted success and step count (expected on the same
  software and machine kind: the benchmark is deterministic);
* ``within tolerance``: outcomes differ on another machine kind or other package versions, with at most
  :func:`~pvr_gym.bench.machine.allowed_flips` success flips among the drawn episodes (across CPUs and
  GL drivers a few borderline episodes flip; step counts alone are not counted);
* ``refuted``: beyond that, or any difference on the submission's own machine kind and versions; the
  episodes whose outcome differs are named. :func:`judge` decides, and the record says which rule.

:func:`verify` with a fresh nonce makes a record the board shows (:func:`record`). ``--nonce`` or
``--seed`` repeats a draw (a record's, or a CI audit's) and is never recorded. :func:`audit` is what CI
runs at every landing: a fresh nonce of its own for every verified submission, so no one who writes a
file of the board knows the draw in advance (docs/leaderboard.md, "Threat model").

An episode's outcome must not depend on the schedule (which episodes share its steps), or a sample
rerun alone would differ from the submitted run for no fault of the submitter: see
:func:`replays_a_subset` for when only the drawn episodes are rerun and when their whole jobs are.

What it proves: that this install, given the submission's suite, PVR weights (same sha256), dtype and
runtime, produces the drawn episodes' outcomes. What it does not: that the submitted code is the code
that ran beyond what the package versions say, or anything about the episodes not drawn
(:func:`miss_probability`: the chance a draw misses every altered episode).

Examples:
    >>> v = verify("leaderboard/submissions/efficientnet-lite2-quick-....json", jobs=1, episodes=4)
    >>> v.verdict, v.nonce
    ('identical', '3f9c...')
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pvr_gym.bench.machine import (
    CROSS_KIND_FLIP_RATE,
    FALSE_REFUTATION_RATE,
    allowed_flips,
    describe,
    same_kind,
)
from pvr_gym.board.files import sha256_of, verifications_of
from pvr_gym.board.verification_record import (
    SCHEME,
    binding_problem,
    canonical_sha256,
    derive_seed,
    draw,
    new_nonce,
    record_problems,
    success_flips,
)

__all__ = [
    "Audit",
    "Recheck",
    "Verification",
    "VerificationRefused",
    "audit",
    "draw",
    "judge",
    "miss_probability",
    "recheck",
    "record",
    "verifications_of",
    "verify",
]

EXIT_CODES = {"identical": 0, "refuted": 1, "within tolerance": 3}  # 2: cannot verify (see VerificationRefused)


class VerificationRefused(RuntimeError):
    """This machine cannot verify the submission (says what is needed)."""


@dataclasses.dataclass
class Verification:
    submission: str
    submission_sha256: str
    verdict: str
    seed: int
    jobs: list[dict[str, Any]]
    episodes: int
    identical: int
    differing: list[dict[str, Any]]
    date: str
    machine: dict[str, Any]
    versions: dict[str, str]
    version_differences: dict[str, list]
    seconds: float
    rule: str = ""  # how the verdict was reached: exact (same machine kind) or the cross-kind allowance
    scheme: int = SCHEME
    nonce: str = ""  # "" when the draw's seed was given (a reproduction: never recorded)
    submission_canonical_sha256: str = ""
    fresh: bool = dataclasses.field(default=False, repr=False)  # the nonce was drawn here, now: recordable

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        del d["fresh"]
        if not self.nonce:
            d.pop("nonce")
            d["scheme"] = 1
        return d

    def format(self) -> str:
        lines = [
            f"verification of {self.submission}: {self.verdict.upper()} ({self.identical}/{self.episodes} episodes "
            f"identical; {f'nonce {self.nonce}, ' if self.nonce else ''}seed {self.seed}; {self.seconds:.0f} s)",
            "drawn: "
            + "; ".join(f"{j['task']} {j['method']} s{j['seed']} episodes {j['episode_seeds']}" for j in self.jobs),
        ]
        if self.rule:
            lines.append(f"rule: {self.rule}")
        if self.version_differences:
            lines.append(
                "package versions differ from the submission's (so outcomes may too): "
                + ", ".join(f"{k} {v[0]} -> {v[1]}" for k, v in self.version_differences.items())
            )
        for d in self.differing:
            lines.append(
                f"  differs: {d['task']} {d['method']} s{d['seed']} {d['condition']} episode {d['episode_seed']}: "
                f"submitted success={d['submitted']['success']} steps={d['submitted']['steps']}, "
                f"rerun success={d['rerun']['success']} steps={d['rerun']['steps']}"
            )
        return "\n".join(lines)


def versions_match(recorded: dict[str, str], here: dict[str, str]) -> bool:
    """Whether ``here`` has every version a record names, the lock included. Compared on the record's own
    keys, so a record made before a key was recorded (the lock, say) still compares on what it names.

    Examples:
        >>> versions_match({"numpy": "2.4.6"}, {"numpy": "2.4.6", "lock": "cpu:ab12"})
        True
        >>> versions_match({"numpy": "2.4.6", "lock": "cpu:ab12"}, {"numpy": "2.4.6", "lock": "none"})
        False
    """
    return all(here.get(k) == v for k, v in recorded.items())


def replays_a_subset(runtime: str) -> bool:
    """Whether the drawn episodes alone can be rerun and still match: an episode's outcome must not depend
    on the episodes that share its steps. The policy is called on fixed-size batches
    (:func:`~pvr_gym.baselines.evaluate.predict_rows`); ONNX Runtime's CPU encoder gives the same
    features at every batch size (measured bitwise, batch 1-4), PyTorch's does not at batch 1 (~7e-7), so
    a job of a ``torch``-runtime submission is rerun whole, in the submission's schedule.
    """
    return runtime == "onnx"


def judge(
    identical: int,
    episodes: int,
    differing: list[dict[str, Any]],
    submitted_on: dict[str, Any],
    here: dict[str, Any],
    version_differences: dict[str, list],
    alpha: float = FALSE_REFUTATION_RATE,
) -> tuple[str, str]:
    """The verdict on a rerun of ``episodes`` drawn episodes, and the rule that gave it.

    On the submission's own machine kind with its package versions the benchmark is deterministic, so
    any difference refutes. Elsewhere success may flip on a few borderline episodes (step counts more
    often): the submission stands if at most :func:`~pvr_gym.bench.machine.allowed_flips` of the drawn
    episodes flip success; steps alone are not counted.
    """
    if identical == episodes:
        return "identical", "every drawn episode identical"
    own_kind = same_kind(submitted_on, here)
    if own_kind and not version_differences:
        return "refuted", (
            f"same machine kind ({describe(here)}) and package versions as the submission: the benchmark is "
            "deterministic there, so every drawn episode must be identical"
        )
    flips = success_flips(differing)
    allowed = allowed_flips(episodes, alpha=alpha)
    why = "other package versions" if own_kind else "another machine kind"
    rule = (
        f"{why} than the submission's ({describe(submitted_on)} -> {describe(here)}): at most {allowed} of "
        f"{episodes} success flips (P <= {alpha:.2g} for an honest run at the measured "
        f"cross-kind flip rate {CROSS_KIND_FLIP_RATE:.1%}); {flips} flipped"
    )
    return ("within tolerance" if flips <= allowed else "refuted"), rule


def _check_provenance(data: dict[str, Any]):
    """The suite, the encoder (same weights) and the device the submission needs, or a refusal naming
    what is missing."""
    import torch

    from pvr_gym import encoders
    from pvr_gym.bench.jobs import load_suite_encoder
    from pvr_gym.bench.suites import get_suite
    from pvr_gym.encoders.weights import WeightsNotFoundError

    suite = get_suite(data["suite"]["name"], data["suite"]["version"])
    pvr = data["pvr"]["name"]
    try:
        encoders.get_spec(pvr)
    except ValueError:
        raise VerificationRefused(
            f"PVR {pvr!r} is not installed here: install the package that registers it (a pvr-gym plugin), then retry"
        ) from None
    machine = data.get("machine", {})
    device = machine.get("device", "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise VerificationRefused(
            f"the submission ran on {device} ({machine.get('gpu', 'a GPU')}); this machine has no CUDA GPU. "
            "Verify it on a GPU machine"
        )
    try:
        enc = load_suite_encoder(suite, pvr, device, machine.get("dtype"), machine.get("runtime"))
    except WeightsNotFoundError as exc:
        raise VerificationRefused(f"the weights of {pvr!r} are not here: {exc}") from None
    if enc.weights_sha256 != data["pvr"]["weights_sha256"]:
        raise VerificationRefused(
            f"the local weights of {pvr!r} (sha256 {str(enc.weights_sha256)[:12]}) are not the submission's "
            f"({str(data['pvr']['weights_sha256'])[:12]}): its episodes cannot be rerun with them"
        )
    return suite, enc, device, machine


def verify(
    path: str | Path,
    jobs: int = 1,
    episodes: int = 4,
    seed: int | None = None,
    workdir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    nonce: str | None = None,
    alpha: float = FALSE_REFUTATION_RATE,
) -> Verification:
    """Rerun a random sample of the submission at ``path`` and compare (see module docstring).

    The draw's seed is derived from the submission's canonical hash and ``nonce`` (default: a fresh
    one, which makes the result recordable). A given ``nonce`` or ``seed`` repeats an earlier draw.
    ``alpha`` is the chance an honest submission is refuted on another machine kind (the tolerance).
    ``workdir`` holds the rerun's results folder (default: under ``PVR_GYM_HOME/verify``): an
    interrupted verification resumes, and a second one of the same submission reuses what is done.
    """
    if seed is not None and nonce is not None:
        raise ValueError("give a nonce (the scheme's draw) or a seed (a raw draw), not both")
    from pvr_gym.bench.jobs import Job, _record_key, all_records, run_job
    from pvr_gym.bench.machine import machine_info
    from pvr_gym.bench.reference import compare
    from pvr_gym.board.validate import validate
    from pvr_gym.data.demos import package_versions
    from pvr_gym.files import pvr_gym_home

    path = Path(path)
    problems = validate(path)
    if problems:
        raise VerificationRefused(
            f"{path} is not a valid submission, so there is nothing to verify: " + "; ".join(problems)
        )
    data = json.loads(path.read_text())
    digest = sha256_of(path)
    canonical = canonical_sha256(data)
    suite, enc, device, machine = _check_provenance(data)
    fresh = seed is None and nonce is None
    if seed is None:
        nonce = new_nonce() if nonce is None else nonce
        seed = derive_seed(canonical, nonce)
    say = progress or (lambda _m: None)
    sample = draw(data["records"], jobs, episodes, int(seed))
    say(
        (f"nonce {nonce} -> seed {seed}: " if nonce else f"given seed {seed} (a reproduction; not recordable): ")
        + "; ".join(f"{j['task']} {j['method']} s{j['seed']} {j['episode_seeds']}" for j in sample)
    )
    out = (
        Path(workdir)
        if workdir
        else pvr_gym_home() / "verify" / f"{data['suite']['name']}-{data['pvr']['name']}-{digest[:12]}"
    )
    start = time.perf_counter()
    whole = not replays_a_subset(enc.runtime)
    if whole:
        say(
            f"runtime {enc.runtime!r}: its encoder rounds differently at batch 1, so each drawn job is rerun whole "
            "(the submission's schedule) and the drawn episodes are compared"
        )
    for j in sample:
        job = Job(
            suite,
            j["task"],
            suite.method(j["method"]),
            j["seed"],
            out,
            data["pvr"]["name"],
            device,
            dtype=machine.get("dtype"),
            runtime=enc.runtime,
        )
        run_job(job, progress=say, episode_seeds=None if whole else j["episode_seeds"])
    drawn = {
        (j["task"], j["method"], j["seed"], c.name, e)
        for j in sample
        for c in suite.conditions
        for e in j["episode_seeds"]
    }
    rerun = [r for r in all_records(out) if _record_key(r) in drawn]
    submitted = [r for r in data["records"] if _record_key(r) in drawn]
    report = compare(rerun, submitted)
    if report.verdict == "incomplete":
        raise RuntimeError(f"the rerun in {out} is missing {report.missing} drawn episodes; run verify again to resume")
    mine = {_record_key(r): r for r in rerun}
    differing = []
    for r in sorted(submitted, key=_record_key):
        key = _record_key(r)
        if (r["success"], r["steps"]) != (mine[key]["success"], mine[key]["steps"]):
            differing.append(
                {
                    **dict(zip(("task", "method", "seed", "condition", "episode_seed"), key, strict=True)),
                    "submitted": {"success": r["success"], "steps": r["steps"]},
                    "rerun": {"success": mine[key]["success"], "steps": mine[key]["steps"]},
                }
            )
    local = package_versions()
    version_differences = {
        k: [v, local.get(k)] for k, v in sorted(data.get("versions", {}).items()) if local.get(k) != v
    }
    here = machine_info(device, enc.dtype_name, enc.runtime)
    verdict, rule = judge(report.identical, report.episodes, differing, machine, here, version_differences, alpha)
    return Verification(
        submission=path.name,
        submission_sha256=digest,
        verdict=verdict,
        seed=seed,
        jobs=sample,
        episodes=report.episodes,
        identical=report.identical,
        differing=differing,
        date=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        machine=here,
        versions=local,
        version_differences=version_differences,
        seconds=time.perf_counter() - start,
        rule=rule,
        nonce=nonce or "",
        submission_canonical_sha256=canonical,
        fresh=fresh,
    )


class NotRecordable(ValueError):
    """A verification whose draw was given (a seed or nonce) cannot become a board record."""


def record(v: Verification, root: Path | None = None) -> Path:
    """Add ``v`` to ``<leaderboard>/verifications/<submission stem>.json`` (a list, oldest first).

    Only a verification with a nonce drawn when it ran is recorded: a draw someone could choose (a
    given ``--seed`` or ``--nonce``) reproduces a record and never makes one."""
    from pvr_gym.atomic import atomic_write_text
    from pvr_gym.board.files import verifications_file

    if not v.fresh:
        raise NotRecordable(
            "this verification's draw was given (--seed or --nonce): it reproduces a draw and is not recorded; "
            "run `pvr-gym leaderboard verify` without them for a record the board counts"
        )
    path = verifications_file(Path(v.submission).stem, root)
    history = json.loads(path.read_text()) if path.exists() else []
    history.append(v.to_dict())
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(history, indent=1) + "\n")
    return path


@dataclasses.dataclass
class Recheck:
    """One recorded verification rerun from its own draw: does this machine get what the record says?"""

    record_file: str
    submission: str
    claimed: str
    rerun: str | None  # None: this machine cannot rerun it (``reason`` says why)
    agrees: bool
    reason: str
    seconds: float
    rule: str = ""  # "exact" (the record's machine kind and versions) or "same side" (another kind)

    def format(self) -> str:
        if self.rerun is None:
            return f"{self.record_file}: NOT RECHECKED ({self.reason})"
        head = ("agrees exactly" if not self.reason else "agrees") if self.agrees else "CONTRADICTS THE RECORD"
        rule = f" [{self.rule}]" if self.rule else ""
        return (
            f"{self.record_file}: {head}{rule}: recorded {self.claimed}, rerun {self.rerun} ({self.seconds:.0f} s)"
            f"{self.reason}"
        )


def _outcome(verdict: str, identical: int, episodes: int, differing: list[dict[str, Any]]) -> tuple:
    keys = sorted(
        (d.get("task"), d.get("method"), d.get("seed"), d.get("condition"), d.get("episode_seed")) for d in differing
    )
    return verdict, identical, episodes, keys


def recheck(
    root: Path | None = None,
    workdir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[Recheck]:
    """Rerun the latest recorded verification of every submission on the board from the record's own
    draw (its nonce, or an old record's seed), and compare the rerun's outcome with the record's.

    A verification record is otherwise only checked for being *possible* (schema, draw, counts:
    :func:`~pvr_gym.board.verification_record.record_problems`): a hand-written "identical" with the
    right draw would pass. How the rerun must match depends on where it runs
    (:mod:`~pvr_gym.bench.machine`):

    * on the record's machine kind, with its package versions: **exactly** (same verdict, same
      identical count, the same differing episodes), since the benchmark is deterministic there;
    * elsewhere: on the **same side**: the submission stands (identical / within tolerance) in both, or
      is refuted in both. Episode-level differences are reported.

    The latest record is the one the board shows; older ones are history (a refuted try before a fix
    agrees with nothing rerun today). Each rerun is a fresh results folder under ``workdir`` (default
    ``$PVR_GYM_HOME/recheck``), keyed by the submission and seed, so an interrupted recheck resumes;
    demos and features are the home's caches.

    A record this machine cannot rerun (a GPU submission on a CPU machine, weights not here) comes back
    with ``rerun=None`` and its reason.
    """
    from pvr_gym.board.files import ROOT, submissions_dir, verifications_file
    from pvr_gym.files import pvr_gym_home

    root = root or ROOT
    base = Path(workdir) if workdir else pvr_gym_home() / "recheck"
    say = progress or (lambda _m: None)
    out = []
    for sub in sorted(submissions_dir(root).glob("*.json")):
        history = verifications_of(sub, root)
        if not history:
            continue
        v = history[-1]
        where = str(verifications_file(sub.stem, root))
        stale = binding_problem(v, json.loads(sub.read_text())) if v.get("scheme") == SCHEME else None
        if stale:
            out.append(Recheck(where, sub.name, v["verdict"], None, False, f"stale: {stale}", 0.0))
            continue
        claimed = _outcome(v["verdict"], v["identical"], v["episodes"], v["differing"])
        per_job = max(len(j["episode_seeds"]) for j in v["jobs"])
        say(f"recheck {sub.name}: the record's seed {v['seed']}, {len(v['jobs'])} job(s) x {per_job} episode(s)")
        start = time.perf_counter()
        nonce = v.get("nonce") if v.get("scheme") == SCHEME else None
        try:
            r = verify(
                sub,
                jobs=len(v["jobs"]),
                episodes=per_job,
                seed=None if nonce else v["seed"],
                nonce=nonce,
                workdir=base / f"{sub.stem}-seed{v['seed']}",
                progress=say,
            )
        except VerificationRefused as exc:
            out.append(Recheck(where, sub.name, v["verdict"], None, False, str(exc), time.perf_counter() - start))
            continue
        got = _outcome(r.verdict, r.identical, r.episodes, r.differing)
        reason = ""
        if got != claimed:
            reason = (
                f": the record says {v['identical']}/{v['episodes']} identical, differing {claimed[3]}; "
                f"the rerun gives {r.identical}/{r.episodes}, differing {got[3]}"
            )
        exact = same_kind(v["machine"], r.machine) and versions_match(v.get("versions", {}), r.versions)
        if exact:
            agrees, rule = got == claimed, f"exact: the record's machine kind and versions ({describe(r.machine)})"
        else:
            # Across CPUs and GL drivers a few borderline episodes flip (that is what "within tolerance" is
            # for), so a rerun elsewhere need not match episode for episode; it must reach the same side.
            agrees = (r.verdict == "refuted") == (v["verdict"] == "refuted")
            rule = f"same side: recorded on {describe(v['machine'])}, rerun on {describe(r.machine)}"
        out.append(Recheck(where, sub.name, v["verdict"], r.verdict, agrees, reason, time.perf_counter() - start, rule))
    return out


@dataclasses.dataclass
class Audit:
    """One submission audited from a fresh draw: nobody knew it before this run."""

    submission: str
    verification: Verification | None  # None: this machine cannot rerun it (``reason`` says why)
    reason: str = ""

    @property
    def passed(self) -> bool:
        return self.verification is not None and self.verification.verdict != "refuted"

    def format(self) -> str:
        if self.verification is None:
            return f"{self.submission}: NOT AUDITED ({self.reason})"
        v = self.verification
        return (
            f"{self.submission}: {v.verdict.upper()} ({v.identical}/{v.episodes} identical; {v.seconds:.0f} s); "
            f"repeat with `pvr-gym leaderboard verify leaderboard/submissions/{self.submission} --jobs "
            f"{len(v.jobs)} --episodes {max(len(j['episode_seeds']) for j in v.jobs)} --nonce {v.nonce} --no-record`"
            + (f"\n{v.format()}" if v.verdict == "refuted" else "")
        )


def audit(
    root: Path | None = None,
    jobs: int = 1,
    episodes: int = 4,
    workdir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[Audit]:
    """Rerun a fresh draw of every submission the board shows as verified (its latest record possible
    and bound to its content): what ``.ci/run`` does at every landing.

    Each submission's draw comes from a nonce drawn here and now (printed), so the draw is unknown to
    whoever wrote the submission and its record, and a change to the board cannot narrow what is
    audited: every verified row is, every run. Unverified rows are skipped (the board says they are
    not verified). Reruns go to ``workdir`` (default ``$PVR_GYM_HOME/audit``), one folder per
    submission, so reruns of earlier audits are reused where the draws overlap.

    Every run draws afresh, so on another machine kind each audit is a new chance to refute an honest
    submission: the tolerance of each is set for a chance of ``FALSE_REFUTATION_RATE / n`` over the ``n``
    audited (Bonferroni), so a whole honest board fails CI with chance at most ``FALSE_REFUTATION_RATE``.
    """
    from pvr_gym.board.files import ROOT, submissions_dir
    from pvr_gym.files import pvr_gym_home

    root = root or ROOT
    base = Path(workdir) if workdir else pvr_gym_home() / "audit"
    say = progress or (lambda _m: None)
    verified = []
    for sub in sorted(submissions_dir(root).glob("*.json")):
        history = verifications_of(sub, root)
        data = json.loads(sub.read_text())
        if history and not record_problems(history[-1], data) and not binding_problem(history[-1], data):
            verified.append(sub)
    alpha = FALSE_REFUTATION_RATE / max(1, len(verified))
    out = []
    for sub in verified:
        say(f"audit {sub.name}: a fresh draw of {jobs} job(s) x {episodes} episode(s)")
        try:
            v = verify(sub, jobs=jobs, episodes=episodes, workdir=base / sub.stem, progress=say, alpha=alpha)
        except VerificationRefused as exc:
            out.append(Audit(sub.name, None, str(exc)))
            continue
        out.append(Audit(sub.name, v))
    return out


def miss_probability(records: list[dict[str, Any]], altered: set[tuple], jobs: int, episodes: int) -> float:
    """The chance that one draw of ``jobs`` x ``episodes`` from ``records`` contains none of the
    ``altered`` episodes (keys ``(task, method, seed, condition, episode_seed)``), exactly: the draw picks
    jobs uniformly without replacement, then episode seeds uniformly without replacement within each job,
    and an episode seed is drawn in every condition. It is what a forger who cannot know the draw wins
    per try, and a verified board's false assurance per audit.

    >>> recs = [{"task": "T", "method": "m", "seed": 0, "condition": "c", "episode_seed": e} for e in range(4)]
    >>> miss_probability(recs, {("T", "m", 0, "c", 0)}, jobs=1, episodes=2)
    0.5
    """
    import itertools
    import math
    from collections import defaultdict

    seeds: dict[tuple, set[int]] = defaultdict(set)
    bad: dict[tuple, set[int]] = defaultdict(set)
    for r in records:
        seeds[(r["task"], r["method"], int(r["seed"]))].add(int(r["episode_seed"]))
    for task, method, s, _condition, e in altered:
        bad[(task, method, int(s))].add(int(e))
    all_jobs = sorted(seeds)

    def clean(job: tuple) -> float:
        n, k = len(seeds[job]), min(episodes, len(seeds[job]))
        return math.comb(n - len(bad[job]), k) / math.comb(n, k)

    picks = list(itertools.combinations(all_jobs, min(jobs, len(all_jobs))))
    return sum(math.prod(clean(j) for j in pick) for pick in picks) / len(picks)
