"""The README's Quick start has exactly two command lines and its API tour runs."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def blocks(lang):
    return re.findall(
        rf"```{lang}\n(.*?)```", README.read_text(encoding="utf-8"), re.DOTALL
    )


def test_quick_start_has_two_lines():
    text = README.read_text(encoding="utf-8")
    quick = text[text.index("## Quick start") :]
    (block,) = re.findall(r"```sh\n(.*?)```", quick, re.DOTALL)[:1]
    lines = [ln for ln in block.splitlines() if ln.strip() and not ln.startswith("#")]
    assert len(lines) == 2
    assert "reproduce" in lines[0] and "pytest" in lines[1]


def test_api_tour_runs(capsys):
    code = blocks("python")[0]
    exec(compile(code, str(README), "exec"), {})  # noqa: S102 -- runs our own README
    first, hc, kv = capsys.readouterr().out.strip().split("\n")
    # min_bias_damping on the README's grid: the ch3 value (1.4166 N·s/m) to the
    # bisection precision; the grid ends at the binding frequency 1000 rad/s.
    assert abs(float(first) - 1.41663) < 1e-4
    # Hunt–Crossley single stage after 4 s of noiseless data: within 1 % of
    # (1000, 1000, 1.2) — the residual is the log-linearisation bias (7.33)
    # (|Bc ẋ / Kc| ≤ 0.024 here) plus the tail of the convergence.
    kc, bc, n = (float(v) for v in hc.strip("[]").split())
    assert (
        abs(kc / 1000 - 1) < 0.01
        and abs(bc / 1000 - 1) < 0.01
        and abs(n / 1.2 - 1) < 0.01
    )
    # BLMF on exact Kelvin–Voigt data converges to (300, 5) to print precision.
    k, b = (float(v) for v in kv.strip("[]").split())
    assert abs(k - 300) < 1e-6 and abs(b - 5) < 1e-6


def test_time_domain_example_runs(capsys):
    tour, time_domain = blocks("python")[:2]
    namespace = {}
    exec(
        compile(tour.split("from teleop_drake.estimation")[0], str(README), "exec"),  # noqa: S102
        namespace,
    )
    exec(compile(time_domain, str(README), "exec"), namespace)  # noqa: S102
    status, signals = capsys.readouterr().out.strip().split("\n")[-2:]
    assert status.split()[0] in ("completed", "unstable")
    assert "'master'" in signals and "'commands'" in signals


def test_bring_your_own_controller_runs(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = blocks("python")[2]
    exec(compile(code, str(README), "exec"), {})  # noqa: S102 -- runs our own README
    b_min, status, *_ = capsys.readouterr().out.split()
    assert status == "completed" and float(b_min) >= 0
    from teleop_drake.scenario import load_scenario

    assert load_scenario("mine.yaml") == load_scenario("custom_position_force")


def test_closed_loop_and_measured_data_section_runs(capsys, monkeypatch):
    code = blocks("python")[3]
    monkeypatch.chdir(README.parent)  # the example reads tests/data/...
    exec(compile(code, str(README), "exec"), {})  # noqa: S102 -- runs our own README
    unstable, crit, sampled, verdict, mu, kmax, roundtrip = (
        capsys.readouterr().out.strip().split("\n")
    )
    # (5.23), issue 13's independently checked numbers (printed to 4 digits here)
    assert unstable == "2 0.2845+11.2452j"
    assert crit == "0.0819 12.729"
    assert sampled == "0.3692+11.2207j"  # = the Drake growth (tests/diagrams)
    # force–position is not absolutely stable; μ and K_max of the noisy file
    # (the noiseless model gives K_max within 5 %, tests/twoport/test_measured.py)
    assert verdict == "False η < 1"
    assert 0.9 < float(mu) < 1.0 and 250 < float(kmax) < 290
    assert float(roundtrip) < 1e-12  # Touchstone 'ri' keeps repr precision
