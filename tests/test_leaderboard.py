"""Leaderboard: valid submissions pass; tampering, wrong suites, gaps, bad types, truncation and
duplicates are refused with their reason; the built board shows every submission."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from pvr_gym.bench import summarize
from pvr_gym.board import leaderboard, render
from pvr_gym.board import validate as validate_mod

from conftest import smoke_submission

pytest.importorskip("jsonschema")
pytestmark = pytest.mark.usefixtures("test_pvrs_registered")


def _submission(success=lambda m, c, e: e % 2 == 0):
    return smoke_submission(success)


def _write(tmp_path, data, name="sub.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_valid_submission_passes(tmp_path):
    assert leaderboard.validate(_write(tmp_path, _submission())) == []


@pytest.mark.parametrize(
    "tamper, reason",
    [
        (
            lambda d: d["aggregates"]["global"]["clean"]["mean"].__setitem__(0, 0.99),
            r"aggregates: at \$\.aggregates\.global\.clean\.mean\[0\]",
        ),
        (lambda d: d["suite"].__setitem__("hash", "0" * 64), "is not this pvr-gym's 'smoke'"),
        (lambda d: d["suite"].__setitem__("name", "tiny"), "unknown suite 'tiny'"),
        (
            lambda d: d.__setitem__("records", [r for r in d["records"] if r["seed"] != 0 or r["episode_seed"] != 1]),
            "missing episodes",
        ),
        (
            lambda d: d["records"][0].__setitem__("success", "yes"),
            r"schema: at \$\.records\[0\]\.success: 'yes' is not of type 'boolean'",
        ),
        (lambda d: d["records"].append(dict(d["records"][0])), "duplicated"),
        (
            lambda d: d["records"].append({**d["records"][0], "success": not d["records"][0]["success"]}),
            "contradictory",
        ),
        (lambda d: d["records"].append({**d["records"][0], "episode_seed": 777}), "not in the 'smoke' protocol"),
        (lambda d: d["pvr"].__setitem__("weights_sha256", "abc"), r"schema: at \$\.pvr\.weights_sha256"),
        (lambda d: d.pop("machine"), "'machine' is a required property"),
    ],
)
def test_refusals_name_their_reason(tmp_path, tamper, reason):
    data = _submission()
    tamper(data)
    problems = leaderboard.validate(_write(tmp_path, data))
    assert problems and any(re.search(reason, p) for p in problems), problems


def test_truncated_huge_and_non_json_files(tmp_path, monkeypatch):
    text = json.dumps(_submission())
    (tmp_path / "trunc.json").write_text(text[: len(text) // 2])
    assert "looks truncated" in leaderboard.validate(tmp_path / "trunc.json")[0]
    (tmp_path / "junk.json").write_bytes(b"\xff\xfe not json")
    assert "not UTF-8" in leaderboard.validate(tmp_path / "junk.json")[0]
    (tmp_path / "text.json").write_text("hello")
    assert "not valid JSON" in leaderboard.validate(tmp_path / "text.json")[0]
    monkeypatch.setattr(validate_mod, "MAX_BYTES", 100)
    assert "limited to" in leaderboard.validate(_write(tmp_path, _submission()))[0]
    assert "no such file" in leaderboard.validate(tmp_path / "missing.json")[0]


def test_cli_refusal_is_a_clear_error_not_a_traceback(tmp_path, capsys):
    from pvr_gym.cli import main

    data = _submission()
    data["aggregates"]["global"]["clean"]["mean"][0] = 0.123
    assert main(["leaderboard", "validate", str(_write(tmp_path, data))]) == 2
    err = capsys.readouterr().err
    assert "refused" in err and "Traceback" not in err


@pytest.fixture
def board(tmp_path, monkeypatch):
    root = tmp_path / "lb"
    (root / "submissions").mkdir(parents=True)
    return root


def test_submit_and_build_show_every_submission(tmp_path, board):
    a = _submission()
    b = _submission(success=lambda m, c, e: m == "global+te" or e == 0)
    b["pvr"]["name"] = "other-pvr"
    b = json.loads(json.dumps({**b, **summarize(b["records"])}))
    for i, d in enumerate((a, b)):
        dest = leaderboard.submit(_write(tmp_path, d, f"s{i}.json"), root=board)
        assert dest.parent == board / "submissions"
    with pytest.raises(leaderboard.SubmissionError, match="out of date"):
        leaderboard.build(root=board, check=True)
    leaderboard.build(root=board)
    leaderboard.build(root=board, check=True)
    md = (board / "README.md").read_text()
    assert "my-pvr" in md and "other-pvr" in md and "Reported by the paper (not reproduced here)" in md
    ranked = [line for line in md.splitlines() if line.startswith("| 1 |") or line.startswith("| 2 |")]
    assert "other-pvr" in ranked[0]  # higher clean success ranks first
    page = (board / "index.html").read_text()
    assert page.count("<tr><td data-v=") == 2
    bad = _submission()
    bad["records"] = bad["records"][:-1]
    with pytest.raises(leaderboard.SubmissionError, match="missing episodes"):
        leaderboard.submit(_write(tmp_path, bad, "bad.json"), root=board)


def test_committed_submissions_validate_and_board_is_current():
    root = Path(leaderboard.__file__).resolve().parents[1] / "leaderboard"
    for path in sorted((root / "submissions").glob("*.json")):
        assert leaderboard.validate(path) == [], path
    leaderboard.build(check=True)


def test_page_in_a_headless_browser(tmp_path, board):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    leaderboard.submit(_write(tmp_path, _submission()), root=board)
    other = _submission(success=lambda m, c, e: m == "global+te" or e == 0)  # higher clean success: ranked first
    other["pvr"]["name"] = "other-pvr"
    leaderboard.submit(_write(tmp_path, other, "other.json"), root=board)
    leaderboard.build(root=board)
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--enable-logging=stderr",
        "--v=0",
    ]
    url = (board / "index.html").as_uri()
    dom = subprocess.run([chromium, *flags, "--dump-dom", url], capture_output=True, text=True, timeout=120)
    assert 'data-rows="2"' in dom.stdout, dom.stderr[-2000:]  # the page's script ran and counted the rows
    assert "my-pvr" in dom.stdout
    console_errors = [
        line for line in dom.stderr.splitlines() if "CONSOLE" in line and ("Error" in line or "Uncaught" in line)
    ]
    assert not console_errors, console_errors
    # Click column headers in the browser (the page's own handlers sort): PVR twice, then clean success.
    clicks = """<script>
const order = () => Array.from(document.querySelectorAll("table#board tbody tr")).map(r => r.children[1].textContent);
const ths = document.querySelectorAll("table#board th"), seen = [order()];
for (const col of [1, 1, 3]) { ths[col].click(); seen.push(order()); }
document.body.dataset.orders = JSON.stringify(seen);
</script></body>"""
    clicked = tmp_path / "clicked.html"
    clicked.write_text((board / "index.html").read_text().replace("</body>", clicks))
    dom = subprocess.run(
        [chromium, *flags, "--dump-dom", clicked.as_uri()], capture_output=True, text=True, timeout=120
    )
    found = re.search(r'data-orders="([^"]*)"', dom.stdout)
    assert found, dom.stderr[-2000:]
    orders = json.loads(found.group(1).replace("&quot;", '"'))
    assert orders == [
        ["other-pvr", "my-pvr"],  # as built: clean success, descending
        ["my-pvr", "other-pvr"],  # PVR ascending
        ["other-pvr", "my-pvr"],  # PVR again: descending
        ["my-pvr", "other-pvr"],  # global+te clean, ascending: 50% before 100%
    ], orders
    shot = tmp_path / "board.png"
    subprocess.run(
        [chromium, *flags, f"--screenshot={shot}", "--window-size=1200,900", url], capture_output=True, timeout=120
    )
    assert shot.exists() and shot.stat().st_size > 10_000


def test_board_shows_paired_pvr_differences_to_the_floor_and_the_default(tmp_path, board):
    from pvr_gym.bench.compare_pvrs import pvr_differences

    rules = {  # global+te success per episode seed e, in every condition
        "efficientnet-lite2": lambda m, c, e: True,
        "random-efficientnet-lite2": lambda m, c, e: c == "clean" and e % 2 == 0,
        "my-pvr": lambda m, c, e: e % 2 == 0,
    }
    subs = {}
    for name, rule in rules.items():
        d = smoke_submission(rule, pvr=name)
        subs[name] = d
        leaderboard.submit(_write(tmp_path, d, f"{name}.json"), root=board)
    entries = [(n, d["records"]) for n, d in sorted(subs.items())]
    diffs = {(d["pvr"], d["reference"], d["condition"]): d for d in pvr_differences(entries)}
    # By hand: clean success lite2 1.0, random 0.5, my-pvr 0.5; perturbed lite2 1.0, random 0.0, my-pvr 0.5.
    assert diffs[("efficientnet-lite2", "random-efficientnet-lite2", "clean")]["mean_diff"][0] == pytest.approx(0.5)
    assert diffs[("my-pvr", "random-efficientnet-lite2", "perturbed")]["mean_diff"][0] == pytest.approx(0.5)
    assert diffs[("my-pvr", "efficientnet-lite2", "clean")]["mean_diff"][0] == pytest.approx(-0.5)
    assert ("random-efficientnet-lite2", "random-efficientnet-lite2", "clean") not in diffs
    assert all(d["resolved"] == (d["mean_diff"][1] > 0 or d["mean_diff"][2] < 0) for d in diffs.values())
    leaderboard.build(root=board)
    md = (board / "README.md").read_text()
    section = md.split("## Paired PVR differences", 1)[1].split("## Reported by the paper", 1)[0]
    assert "| smoke v1 | my-pvr | efficientnet-lite2 | global+te | clean | -50.0 [" in section
    assert "no: not resolved" in section or "| yes |" in section


def _results_folder(tmp_path, data, name):
    """A results folder as `pvr-gym bench` leaves it: meta.json plus results.jsonl."""
    folder = tmp_path / name
    folder.mkdir()
    meta = {k: data[k] for k in ("schema", "schema_version", "suite", "pvr", "versions", "machine")}
    (folder / "meta.json").write_text(json.dumps(meta))
    (folder / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in data["records"]))
    return folder


def test_report_of_several_folders_prints_paired_pvr_differences(tmp_path, capsys):
    from pvr_gym.cli import main

    good = smoke_submission(lambda m, c, e: True, pvr="efficientnet-lite2")
    floor = smoke_submission(lambda m, c, e: e % 2 == 0, pvr="random-efficientnet-lite2")
    folders = [_results_folder(tmp_path, d, d["pvr"]["name"]) for d in (good, floor)]
    assert main(["report", *map(str, folders)]) in (0, None)
    out = capsys.readouterr().out
    section = out.split("## Paired PVR differences", 1)[1]
    # By hand: lite2 succeeds everywhere, the floor on even episode seeds: +50 points in each condition.
    assert "| smoke v1 | efficientnet-lite2 | random-efficientnet-lite2 | global+te | clean | +50.0 [" in section
    assert "| random-efficientnet-lite2 | efficientnet-lite2 |" not in section  # the mirror of default minus floor

    # Another suite version is named and never compared; two folders of one PVR are refused.
    other = smoke_submission(lambda m, c, e: True, pvr="mobilenet-v2")
    other["suite"] = {**other["suite"], "version": 99, "hash": "f" * 64}
    odd = _results_folder(tmp_path, other, "other")
    assert main(["report", str(folders[0]), str(odd)]) in (0, None)
    out = capsys.readouterr().out.split("## Paired PVR differences", 1)[1]
    assert "never compared" in out and "smoke v99" in out and "Nothing to compare" in out
    assert main(["report", str(folders[0]), str(folders[0])]) == 2
    assert "one results folder per PVR" in capsys.readouterr().err


@pytest.mark.parametrize(
    "pvr, sha, reason",
    [
        ("dinov2-vitb14", "b" * 64, r"weights bbbbbbbbbbbb are not 'dinov2-vitb14''s: expected the registry's"),
        ("no-such-pvr", "a" * 64, r"'no-such-pvr' is not a registered PVR nor one of an installed plugin"),
        ("efficientnet-lite2", None, r"'efficientnet-lite2' is pretrained, but the submission names no weights"),
        ("random-efficientnet-lite2", "a" * 64, r"has random weights, but the submission names weights"),
    ],
)
def test_relabelled_or_unregistered_submissions_are_refused(tmp_path, pvr, sha, reason):
    d = _submission()
    d["pvr"] = {"name": pvr, "weights_sha256": sha}
    problems = leaderboard.validate(_write(tmp_path, d))
    assert any(re.search(reason, p) for p in problems), problems


def _verified_board(tmp_path, board):
    """A board with one submission and a verification record as `leaderboard verify` would write it."""
    from pvr_gym.board.files import sha256_of
    from pvr_gym.board.verification_record import canonical_sha256, derive_seed, draw

    path = leaderboard.submit(_write(tmp_path, _submission()), root=board)
    data = json.loads(path.read_text())
    nonce = "5" * 32
    seed = derive_seed(canonical_sha256(data), nonce)
    jobs = draw(data["records"], 1, 1, seed=seed)
    record = {
        "submission": path.name,
        "submission_sha256": sha256_of(path),
        "scheme": 2,
        "nonce": nonce,
        "submission_canonical_sha256": canonical_sha256(data),
        "verdict": "identical",
        "seed": seed,
        "jobs": jobs,
        "episodes": 2,  # one episode seed in the smoke suite's two conditions
        "identical": 2,
        "differing": [],
        "date": "2026-12-18T00:00:00Z",
        "machine": {"cpus": 2, "device": "cpu", "runtime": "onnx"},
    }
    vfile = board / "verifications" / f"{path.stem}.json"
    vfile.parent.mkdir(parents=True, exist_ok=True)
    return path, record, vfile


def test_a_hand_written_verification_record_fails_the_build(tmp_path, board):
    path, record, vfile = _verified_board(tmp_path, board)
    vfile.write_text(json.dumps([record]))
    leaderboard.build(board)  # what the verifier writes is accepted
    assert "identical: 1 job(s), 2 episodes" in (board / "README.md").read_text()
    other = [s for s in range(20) if s != record["jobs"][0]["episode_seeds"][0]][0]
    forged = {**record, "jobs": [{**record["jobs"][0], "episode_seeds": [other]}]}  # a hand-picked sample
    for bad, reason in [
        (forged, f"not what seed {record['seed']} draws"),
        ({**record, "identical": 1}, "counts do not add up"),
        ({**record, "verdict": "verified!"}, "not one of identical"),
        ({k: v for k, v in record.items() if k != "seed"}, "field 'seed' missing"),
    ]:
        vfile.write_text(json.dumps([bad]))
        with pytest.raises(leaderboard.SubmissionError, match=reason):
            leaderboard.build(board)
    vfile.write_text("{not json")
    with pytest.raises(leaderboard.SubmissionError, match="not a readable JSON verification file"):
        leaderboard.build(board)


def test_malformed_verification_file_is_one_line_from_the_cli(tmp_path, board, capsys):
    from pvr_gym.cli import main

    path, record, vfile = _verified_board(tmp_path, board)
    vfile.write_text("[1, 2]")
    assert main(["leaderboard", "build", "--board", str(board)]) == 2
    err = capsys.readouterr().err
    assert "must be a JSON list of records" in err and "Traceback" not in err


def test_strings_cannot_inject_markdown_rows(tmp_path, board):
    d = _submission()
    d["machine"]["device"] = "cpu\n| 1 | fake | rank v9 | 100% | identical |"
    leaderboard.submit(_write(tmp_path, d), root=board)
    leaderboard.build(board)
    md = (board / "README.md").read_text()
    assert not any(line.startswith("| 1 | fake") for line in md.splitlines())
    assert "&#124; 1 &#124; fake" in md


@pytest.mark.parametrize("name", ["x" * 300, "my-pvr\n| 1 | fake |", "<b>pvr</b>", ""])
def test_pvr_names_that_are_not_names_are_refused(tmp_path, name):
    d = _submission()
    d["pvr"]["name"] = name
    problems = leaderboard.validate(_write(tmp_path, d))
    assert any("is not a PVR name" in p or "schema" in p for p in problems), problems


def test_a_chosen_seed_is_refused(tmp_path, board):
    """Item 1 of issue 44: a seed searched for a draw that misses the altered episodes. The seed must be
    the one the record's nonce derives from the content; any other is refused, whatever it draws."""
    from pvr_gym.board.verification_record import draw

    path, record, vfile = _verified_board(tmp_path, board)
    data = json.loads(path.read_text())
    chosen = record["seed"] + 1
    vfile.write_text(json.dumps([{**record, "seed": chosen, "jobs": draw(data["records"], 1, 1, seed=chosen)}]))
    with pytest.raises(leaderboard.SubmissionError, match=f"seed {chosen} is not the one nonce 5{{32}} derives"):
        leaderboard.build(board)


def test_a_record_of_other_content_is_stale_and_the_row_not_verified(tmp_path, board, capsys):
    """Item 2 of issue 44: outcomes changed outside the drawn episodes, the file's new hash written into
    the record. The draw is derived from the canonical content, so the record no longer stands for it."""
    from pvr_gym.bench import summarize
    from pvr_gym.board.files import sha256_of
    from pvr_gym.cli import main

    path, record, vfile = _verified_board(tmp_path, board)
    vfile.write_text(json.dumps([record]))
    leaderboard.build(board)
    leaderboard.build(board, check=True)
    data = json.loads(path.read_text())
    drawn = {(j["task"], j["method"], j["seed"], e) for j in record["jobs"] for e in j["episode_seeds"]}
    victim = next(r for r in data["records"] if (r["task"], r["method"], r["seed"], r["episode_seed"]) not in drawn)
    victim["success"] = not victim["success"]
    data.update(json.loads(json.dumps(summarize(data["records"]))))
    path.write_text(json.dumps(data, indent=1))
    assert leaderboard.validate(path) == []
    vfile.write_text(json.dumps([{**record, "submission_sha256": sha256_of(path)}]))  # re-pointed
    leaderboard.build(board)
    row = next(ln for ln in (board / "README.md").read_text().splitlines() if "| smoke v" in ln)
    assert "not verified (its record is stale)" in row and "identical" not in row
    assert main(["leaderboard", "build", "--check", "--board", str(board)]) == 2
    assert "stale, made for other content" in capsys.readouterr().err
    # A record of the old scheme (the verifier's free seed) is history, not a verification.
    old = {k: v for k, v in record.items() if k not in ("scheme", "nonce", "submission_canonical_sha256")}
    vfile.write_text(json.dumps([old]))
    with pytest.raises(leaderboard.SubmissionError, match="made under the old scheme"):
        leaderboard.build(board, check=True)


def test_ci_audits_every_verified_row_from_entropy_no_file_of_the_change_sets():
    """Item 3 of issue 44: `.ci/run` once took its recheck scope from leaderboard/ci-base, a file any change
    can edit. Now it audits every verified submission on a fresh nonce and reads no scope from the tree."""
    from pvr_gym.board.files import ROOT

    ci = (ROOT.parent / ".ci" / "run").read_text()
    commands = [ln.strip() for ln in ci.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert ".venv/bin/pvr-gym leaderboard build --check" in commands
    assert ".venv/bin/pvr-gym leaderboard audit" in commands
    assert not any("--since" in c or "ci-base" in c or "RECHECK" in c or "--nonce" in c for c in commands)
    assert not (ROOT / "ci-base").exists()


def _paper(tmp_path, mutate):
    root = Path(__file__).resolve().parents[1] / "leaderboard"
    paper = json.loads((root / "paper_reported.json").read_text())
    mutate(paper)
    return _write(tmp_path, paper, "paper_reported.json")


def test_paper_rows_are_escaped_and_malformed_ones_refused(tmp_path):
    """The paper's table is someone's edit rendered into both pages: names are escaped, numbers must be
    success rates, and a line break in a name is refused (it would add a fake Markdown row)."""

    def hostile_name(p):
        p["rows"][0]["pvr"] = '<img src=x onerror="alert(1)">'

    paper = render.load_paper_reported(_paper(tmp_path, hostile_name))
    page = render.render_html([], paper, [], "")
    md = render.render_markdown([], paper, [], [])
    assert "<img src=x" not in page and "&lt;img src=x" in page
    assert "<img src=x" not in md and "&lt;img src=x" in md
    cases = [
        (lambda p: p["rows"][0].update(clean_te="<img src=x onerror=alert(1)>"), "clean_te must be a success rate"),
        (lambda p: p["rows"][0].update(pvr="DINOv2\n| 1 | fake | 99 |"), "must be one line of printable text"),
        (lambda p: p["rows"][0].update(perturbed_te=float("nan")), "perturbed_te must be a success rate"),
        (lambda p: p["rows"][0].update(clean_plain=140), "clean_plain must be a success rate"),
        (lambda p: p["rows"][0].update(extra="x"), "row 0 needs exactly the keys"),
        (lambda p: p.update(script="<script>"), "needs exactly the keys note, columns, rows"),
    ]
    for mutate, reason in cases:
        with pytest.raises(leaderboard.SubmissionError, match=re.escape(reason)):
            render.load_paper_reported(_paper(tmp_path, mutate))


def test_one_row_per_pvr_suite_version_and_weights(tmp_path, board):
    first = leaderboard.submit(_write(tmp_path, _submission(), "a.json"), root=board)
    copy = _submission()
    copy["machine"]["device"] = "cpu (copy 2)"  # differs only where a row does not look
    with pytest.raises(leaderboard.SubmissionError, match=f"duplicates {re.escape(first.name)}: one row per PVR"):
        leaderboard.submit(_write(tmp_path, copy, "b.json"), root=board)
    # A copy placed by hand is refused by the build too, naming the row it duplicates.
    raw = json.dumps(copy).encode()
    (board / "submissions" / validate_mod.submission_name(copy, raw)).write_bytes(raw)
    with pytest.raises(leaderboard.SubmissionError, match="duplicates"):
        leaderboard.build(board)
