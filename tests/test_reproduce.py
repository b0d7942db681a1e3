"""`run_experiments`: the ledger is atomic, merged by experiment, and says what ran.

The experiments here are tiny fake modules (registered in ``sys.modules``), so
every test runs in milliseconds; the real experiments are covered by
``tests/test_cli.py`` and ``tests/experiments/``.
"""

import json
import types

import pytest

from teleop_drake import __version__, atomic_io
from teleop_drake.claims import make_claim, read_ledger
from teleop_drake.reproduce import ExperimentOutput, run_experiments


def _experiment(name, values, *, error=None, figure=True):
    """A fake experiment module: claims ``name.c<i>`` with ``values``, one figure."""

    def reproduce(out_dir, *, quick, progress):
        if error is not None:
            raise error
        figures = []
        if figure:
            path = out_dir / "fig1_02_test.png"
            path.write_bytes(b"\x89PNG fake")
            figures.append((path, f"Figure of {name}"))
        claims = [
            make_claim(f"{name}.c{i}", "fig. 1.2", 1.0, v, "m", 0.1, f"note {i}")
            for i, v in enumerate(values)
        ]
        return ExperimentOutput(
            claims=claims, figures=figures, results={"values": values}
        )

    module = types.ModuleType(f"fake_experiment_{name}")
    module.reproduce = reproduce
    return module


@pytest.fixture
def registry(monkeypatch):
    """Register fake experiments ``a`` and ``b``; return (registry, install)."""
    reg = {}

    def install(name, *args, **kwargs):
        module = _experiment(name, *args, **kwargs)
        monkeypatch.setitem(__import__("sys").modules, module.__name__, module)
        reg[name] = module.__name__

    install("a", [1.0, 1.05])
    install("b", [1.0, 5.0])
    return reg, install


def ids(ledger):
    return [c.id for c in ledger.claims]


def quiet(_msg):
    pass


def test_full_run_records_what_ran(registry, tmp_path):
    reg, _ = registry
    claims, failures = run_experiments(reg, ["a", "b"], tmp_path, log=quiet)
    assert failures == [] and [c.id for c in claims] == ["a.c0", "a.c1", "b.c0", "b.c1"]
    ledger = read_ledger(tmp_path / "claims.json")
    assert ids(ledger) == ["a.c0", "a.c1", "b.c0", "b.c1"]
    assert ledger.complete and ledger.stale() == []
    assert ledger.run["state"] == "finished" and ledger.run["requested"] == ["a", "b"]
    rec = ledger.experiments["a"]
    assert rec.status == "ok" and rec.package_version == __version__
    assert rec.started <= rec.finished and rec.seconds >= 0
    assert rec.figures == [{"path": "a/fig1_02_test.png", "caption": "Figure of a"}]
    doc = json.loads((tmp_path / "claims.json").read_text())
    assert doc["complete"] is True and doc["claims"][3]["status"] == "differs"


def test_only_merges_by_experiment_and_marks_stale(registry, tmp_path):
    """`--only b` over a full ledger keeps a's claims (before: the ledger shrank to b's)."""
    reg, install = registry
    run_experiments(reg, ["a", "b"], tmp_path, log=quiet)
    first = read_ledger(tmp_path / "claims.json")
    install("b", [1.0])  # b now produces one claim: its old b.c1 row must go
    run_experiments(reg, ["b"], tmp_path, log=quiet)
    ledger = read_ledger(tmp_path / "claims.json")
    assert ids(ledger) == ["a.c0", "a.c1", "b.c0"]
    assert ledger.experiments["a"] == first.experiments["a"]  # a's record is untouched
    assert ledger.stale() == ["a"] and ledger.complete
    report = (tmp_path / "report.md").read_text()
    assert "**Stale**" in report and "ok, stale" in report


def test_repeated_names_run_once(registry, tmp_path):
    """`--only a a` (before: duplicated claim ids in the ledger)."""
    reg, _ = registry
    claims, _ = run_experiments(reg, ["a", "a"], tmp_path, log=quiet)
    assert [c.id for c in claims] == ["a.c0", "a.c1"]
    ledger = read_ledger(tmp_path / "claims.json")
    assert ids(ledger) == ["a.c0", "a.c1"] and ledger.run["requested"] == ["a"]
    assert not ledger.complete  # b never ran


def test_failed_experiment_is_recorded_with_its_reason(registry, tmp_path):
    """Before: a valid-looking ledger silently missing the claims of the failed experiment."""
    reg, install = registry
    run_experiments(reg, ["a", "b"], tmp_path, log=quiet)
    install("b", [], error=RuntimeError("solver diverged at t = 3 s"))
    claims, failures = run_experiments(reg, ["a", "b"], tmp_path, log=quiet)
    assert failures == ["b"] and [c.id for c in claims] == ["a.c0", "a.c1"]
    ledger = read_ledger(tmp_path / "claims.json")
    rec = ledger.experiments["b"]
    assert (
        rec.status == "failed"
        and rec.error == "RuntimeError: solver diverged at t = 3 s"
    )
    assert "Traceback" in rec.traceback and rec.claim_ids == []
    assert ids(ledger) == ["a.c0", "a.c1"] and not ledger.complete
    for name in ("report.md", "report.html"):
        text = (tmp_path / name).read_text()
        assert "failed" in text and "solver diverged at t = 3 s" in text


def test_unimportable_experiment_is_reported_and_others_run(registry, tmp_path):
    """A registry entry whose module cannot be imported fails alone; the rest still run."""
    reg, _ = registry
    reg["bad"] = "teleop_drake.no_such_module"
    logs = []
    claims, failures = run_experiments(reg, ["bad", "a"], tmp_path, log=logs.append)
    assert failures == ["bad"]
    assert [c.id for c in claims] == ["a.c0", "a.c1"]
    assert "Failed" in (tmp_path / "report.md").read_text()
    rec = read_ledger(tmp_path / "claims.json").experiments["bad"]
    assert rec.status == "failed" and "no_such_module" in rec.error


@pytest.mark.parametrize("bad", ["duplicate", "foreign"])
def test_claim_ids_must_be_unique_and_owned(registry, tmp_path, bad):
    reg, install = registry
    if bad == "duplicate":
        module = _experiment("b", [1.0])
        inner = module.reproduce
        module.reproduce = lambda *a, **k: ExperimentOutput(
            claims=inner(*a, **k).claims * 2
        )
        __import__("sys").modules[reg["b"]] = module
        expected = "twice"
    else:
        install("b", [1.0])
        reg["c"] = reg["a"]  # c returns the ids a.c0, a.c1 that a owns
        expected = "belongs to experiment 'a'"
    names = ["a", "b"] if bad == "duplicate" else ["a", "c"]
    _, failures = run_experiments(reg, names, tmp_path, log=quiet)
    assert failures == [names[1]]
    assert expected in read_ledger(tmp_path / "claims.json").experiments[names[1]].error


def test_interrupt_leaves_a_ledger_that_says_so(registry, tmp_path):
    """Before: SIGINT left the old complete-looking ledger beside new results."""
    reg, install = registry
    run_experiments(reg, ["a", "b"], tmp_path, log=quiet)
    install("b", [], error=KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        run_experiments(reg, ["a", "b"], tmp_path, log=quiet)
    ledger = read_ledger(tmp_path / "claims.json")
    assert ledger.run["state"] == "interrupted" and not ledger.complete
    assert (
        ledger.experiments["a"].status == "ok"
        and ledger.experiments["b"].status == "interrupted"
    )
    assert ids(ledger) == ["a.c0", "a.c1"]
    assert "interrupted" in (tmp_path / "report.md").read_text()


def test_killed_run_leaves_a_running_ledger(registry, tmp_path, monkeypatch):
    """A SIGKILL cannot be caught: the ledger written at the start already says "running"."""
    reg, install = registry
    seen = {}

    def spy(out_dir, *, quick, progress):
        seen["ledger"] = read_ledger(tmp_path / "claims.json")
        return ExperimentOutput()

    install("b", [])
    __import__("sys").modules[reg["b"]].reproduce = spy
    run_experiments(reg, ["a", "b"], tmp_path, log=quiet)
    during = seen["ledger"]
    assert during.run["state"] == "running" and not during.complete
    assert during.experiments["b"].status == "running" and ids(during) == [
        "a.c0",
        "a.c1",
    ]


def test_write_error_keeps_the_previous_ledger(registry, tmp_path, monkeypatch):
    """Before: an injected write error destroyed claims.json and left invalid JSON."""
    reg, _ = registry
    run_experiments(reg, ["a", "b"], tmp_path, log=quiet)
    before = (tmp_path / "claims.json").read_bytes()

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic_io.os, "fsync", disk_full)
    with pytest.raises(OSError, match="No space"):
        run_experiments(reg, ["a"], tmp_path, log=quiet)
    assert (tmp_path / "claims.json").read_bytes() == before
    assert not list(tmp_path.glob(".*.tmp"))


def test_unreadable_ledger_is_refused_before_running(registry, tmp_path):
    reg, _ = registry
    (tmp_path / "claims.json").write_text('[{"id": "old format"}]')
    with pytest.raises(ValueError, match="not a claims ledger"):
        run_experiments(reg, ["a"], tmp_path, log=quiet)
    assert not (tmp_path / "a").exists()
    (tmp_path / "claims.json").write_text('{"format": ')
    with pytest.raises(ValueError, match="not a readable claims ledger"):
        run_experiments(reg, ["a"], tmp_path, log=quiet)


def test_concurrent_run_is_refused(registry, tmp_path):
    reg, _ = registry
    with (
        atomic_io.exclusive_lock(tmp_path / ".reproduce.lock", "test"),
        pytest.raises(BlockingIOError, match="in use by another process"),
    ):
        run_experiments(reg, ["a"], tmp_path, log=quiet)


def test_report_summary_first_and_html_self_contained(registry, tmp_path):
    reg, _ = registry
    run_experiments(reg, ["a", "b"], tmp_path, log=quiet)
    md = (tmp_path / "report.md").read_text()
    assert (
        md.index("## Summary")
        < md.index("## Experiment a")
        < md.index("## Experiment b")
    )
    # summary row of b: 1 reproduced, 0 with correction, 1 differs
    assert "| [`b`](#experiment-b) | ok |" in md and "| 1 | 0 | 1 |" in md
    assert "| all |  |  | 3 | 0 | 1 |" in md
    # the figure comes before the claims that cite it ("fig. 1.2" ~ fig1_02_*.png)
    assert md.index("![Figure of a](a/fig1_02_test.png)") < md.index(
        "`a.c0`", md.index("## Experiment a")
    )
    assert "<details><summary>Notes on the 2 a claims</summary>" in md
    page = (tmp_path / "report.html").read_text()
    assert "data:image/png;base64,iVBORyBmYWtl" in page  # base64 of b"\x89PNG fake"
    assert (
        "src='a/" not in page and "<a href='#experiment-b'><code>b</code></a>" in page
    )


def test_cli_exit_codes(registry, tmp_path, monkeypatch, capsys):
    from teleop_drake import cli

    reg, install = registry
    monkeypatch.setattr(cli, "_registry", lambda: reg)
    assert cli.main(["reproduce", "--out", str(tmp_path)]) == 0
    install("b", [], error=RuntimeError("boom"))
    assert cli.main(["reproduce", "--out", str(tmp_path), "--only", "b"]) == 1
    assert "experiments failed: b" in capsys.readouterr().err
    (tmp_path / "claims.json").write_text("garbage")
    with pytest.raises(SystemExit) as e:
        cli.main(["reproduce", "--out", str(tmp_path), "--only", "a"])
    assert (
        e.value.code == 2 and "not a readable claims ledger" in capsys.readouterr().err
    )


@pytest.mark.parametrize(
    "source, expected",
    [
        ("§3.7.1, fig. 3.10(b)", {("3", 10)}),
        (
            "§5.7.2, table 5.1, figs. 5.7–5.10",
            {("5", 7), ("5", 8), ("5", 9), ("5", 10)},
        ),
        ("§5.6, figs. 5.3 vs 5.5", {("5", 3), ("5", 5)}),
        ("app. B, Fig. B.3", {("B", 3)}),
        ("eqs. (5.18)–(5.20)", set()),
    ],
)
def test_claims_are_placed_by_the_figures_they_cite(source, expected):
    from teleop_drake.report import _cited_figures, _figure_numbers

    assert _cited_figures(source) == expected
    assert _figure_numbers("ch5/fig5_07_free_proposed.png") == {("5", 7)}
    assert _figure_numbers("ch7/fig7_02_04_soft.png") == {("7", 2), ("7", 3), ("7", 4)}
    assert _figure_numbers("ch7/fig7_28_29_sines.png") == {("7", 28), ("7", 29)}
    assert _figure_numbers("ch7/figB_03_correcting_gain.png") == {("B", 3)}
    assert _figure_numbers("ch7/figB_table1_spread.png") == set()
    assert _figure_numbers("ch5/ch5_diagram.svg") == set()


def _plotting_experiment():
    def reproduce(out_dir, *, quick, progress):
        import matplotlib.pyplot as plt

        from teleop_drake.reproduce import FigureWriter

        writer = FigureWriter(out_dir)
        fig, ax = plt.subplots()
        ax.plot([0, 1], [0, 1])
        writer.save(fig, "fig1_01_line.png", "A line.")
        return ExperimentOutput(figures=writer.figures)

    module = types.ModuleType("fake_experiment_plotting")
    module.reproduce = reproduce
    return module


@pytest.mark.parametrize("jobs", [1, 2])
def test_quick_runs_write_png_only_full_runs_png_and_pdf(tmp_path, monkeypatch, jobs):
    module = _plotting_experiment()
    monkeypatch.setitem(__import__("sys").modules, module.__name__, module)
    reg = {"p": module.__name__}
    for quick in (True, False):
        out = tmp_path / f"quick{quick}"
        run_experiments(reg, ["p"], out, quick=quick, log=quiet, jobs=jobs)
        written = sorted(f.name for f in (out / "p").glob("fig*"))
        assert written == (
            ["fig1_01_line.png"] if quick else ["fig1_01_line.pdf", "fig1_01_line.png"]
        )
        assert (out / "p" / "fig1_01_line.png").stat().st_size > 1000


def test_pool_starts_the_longest_experiments_first():
    """With no earlier record, the expected cost ranks the experiments (``ch7`` first, not
    last as in chapter order); recorded run times rank them once a ledger has them."""
    from teleop_drake.experiments import EXPECTED_COST, REGISTRY

    from teleop_drake.claims import ExperimentRecord, Ledger
    from teleop_drake.reproduce import _longest_first

    assert sorted(EXPECTED_COST) == sorted(REGISTRY)
    names = [*REGISTRY, "mine"]
    empty = Ledger(names, {})
    assert _longest_first(names, empty) == [*EXPECTED_COST, "mine"]
    recorded = Ledger(
        names,
        {},
        {
            n: ExperimentRecord(status="ok", started="", seconds=seconds)
            for n, seconds in (("ch3", 50.0), ("ch7", 10.0))
        },
    )
    order = _longest_first(names, recorded)
    assert order[-2:] == ["ch3", "ch7"]
    assert order[:-2] == [
        n for n in [*EXPECTED_COST, "mine"] if n not in ("ch3", "ch7")
    ]
