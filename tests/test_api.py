"""The Python API: load with overrides, run, metrics, claims, the log's arrays, from a script."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from coopgrasp import api
from coopgrasp.analysis.metrics import compute_metrics
from tests.conftest import ROOT

IDEAL = ROOT / "experiments/ideal_grasp.yaml"


def test_load_applies_overrides_given_as_a_mapping_or_as_set_strings() -> None:
    exp = api.load(IDEAL, {"duration_s": 3, "object.stiffness_n_per_m": 300, "events": []})
    assert exp.config.duration_s == 3 and exp.config.object.stiffness_n_per_m == 300
    assert exp.config.events == [] and exp.name == "ideal_grasp"
    same = api.load(IDEAL, ["duration_s=3", "object.stiffness_n_per_m=300", "events=[]"])
    assert same.config == exp.config
    more = exp.with_overrides({"robots.serial.controller.gamma": 0.002})
    assert more.config.robots["serial"].controller.gamma == 0.002
    assert more.config.duration_s == 3  # the earlier overrides stay


def test_a_config_mistake_raises_with_its_location() -> None:
    with pytest.raises(api.ConfigError) as info:
        api.load(IDEAL, {"object.mass_kgs": 1.0})
    assert str(info.value).startswith("<--set>:1:")
    assert "unknown key 'mass_kgs'; did you mean 'mass_kg'?" in str(info.value)


def test_run_without_a_log_gives_metrics_and_the_runs_arrays() -> None:
    seen = []
    result = api.run(
        IDEAL, {"duration_s": 4, "events": []}, log=False, progress=lambda d, t: seen.append((d, t))
    )
    assert result.status == "completed" and result.ok and result.log_path is None
    assert result.sim_s == pytest.approx(4.0) and result.real_time_factor > 0
    assert seen and seen[-1] == (4000, 4000)
    data = result.data()
    assert data.count == 4000 and data.force.shape == (4000, 2)
    assert result.metrics.forces[0].first_contact_s is not None
    doc = result.metrics_dict()
    assert json.loads(json.dumps(doc))["forces"][0]["robot"] == "parallel"
    assert "ideal_grasp: completed" in result.summary()


def test_run_with_a_log_reads_back_the_same_numbers(tmp_path) -> None:
    exp = api.load(IDEAL, {"duration_s": 4})
    log = tmp_path / "run.mcap"
    result = api.run(exp, log=log)
    assert result.status == "completed" and result.log_path == log and log.is_file()
    data = result.data()  # read back from the log, as `coopgrasp report` does
    assert data.robot_names == ["parallel", "serial"] and data.count == 4000
    again = compute_metrics(data, data.events, data.width_m)
    assert again.forces[0].first_contact_s == result.metrics.forces[0].first_contact_s
    assert np.allclose(data.force, result.runtime.history.force[: data.count])


def test_run_returns_the_declared_claims_verdicts_as_the_report_judges_them(tmp_path) -> None:
    from coopgrasp.analysis.report import log_claims

    # ideal_grasp's own claims on a 4 s run, one of them made unreachable: settled by 0.5 s
    result = api.run(
        IDEAL, {"duration_s": 4, "expect.settling.within_s": 0.5}, log=tmp_path / "c.mcap"
    )
    assert result.status == "completed"
    verdicts = {c.name: c.passed for c in result.claims}
    assert list(verdicts) == [  # every claim of the file's expect:, in its order
        "grasp_held",
        "settling",
        "recovery",
        "separation_below_width",
        "force_error_rms[0]",
    ]
    assert verdicts["grasp_held"] is True and verdicts["separation_below_width"] is True
    assert verdicts["settling"] is False  # unmet: the run fails, as `coopgrasp run` exits 1
    assert verdicts["recovery"] is None  # the push at 24 s is after the end: not judged
    assert [c.name for c in result.unmet] == ["settling"] and not result.ok
    assert "claimed by 0.5 s" in result.claims[1].figure
    assert result.claims == log_claims(result.data())  # `coopgrasp report`'s, from the log
    assert json.loads(json.dumps(result.claims_dict()))[1]["passed"] is False
    assert "FAIL settling" in result.summary()


@pytest.mark.slow
def test_a_script_runs_stable_grasp_and_gets_its_metrics(tmp_path) -> None:
    script = tmp_path / "grasp.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import json
            from coopgrasp import api

            exp = api.load({str(ROOT / "experiments/stable_grasp.yaml")!r})
            result = api.run(exp, log={str(tmp_path / "stable.mcap")!r})
            data = result.data()
            print(json.dumps({{
                "status": result.status,
                "log": str(result.log_path),
                "metrics": result.metrics_dict(),
                "claims": result.claims_dict(),
                "ok": result.ok,
                "ticks": int(data.count),
                "max_force_n": float(data.force.max()),
            }}))
            """
        )
    )
    proc = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=900, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["status"] == "completed" and out["ticks"] == 40_000 and out["ok"] is True
    claims = {c["name"]: c["passed"] for c in out["claims"]}  # stable_grasp's expect:, all met
    assert len(claims) >= 5 and all(v is True for v in claims.values()), out["claims"]
    assert {"grasp_held", "settling", "recovery"} <= set(claims)
    m = out["metrics"]
    assert m["grasp_held"] is True and m["slip_m"] < 0.001
    assert m["final_separation_m"] < m["width_m"]  # H < W: the block is squeezed
    for f in m["forces"]:  # the paper's 6.2: F_r = 1 N +- 5 % in about 10.5 s, push recovered
        assert 9.0 < f["settling_time_s"] < 12.0, f
        assert f["recovery_s"][0] is not None and f["recovery_s"][0] < 1.5, f
        assert abs(f["steady_state_error_n"]) < 0.05, f
    assert out["max_force_n"] == pytest.approx(
        max(f["peak_force_n"] for f in m["forces"]), abs=1e-4
    )


def test_in_a_notebook_the_summary_is_returned_and_progress_is_plain_lines(
    monkeypatch, capsys
) -> None:
    import rich.console

    monkeypatch.setattr(rich.console, "_is_jupyter", lambda: True)  # as under IPython's kernel
    result = api.run(IDEAL, {"duration_s": 1, "events": []}, log=False, progress=True)
    out = capsys.readouterr().out
    assert "ideal_grasp: 1.0 / 1.0 s simulated (100 %)" in out  # no ipywidgets: lines
    text = result.summary()
    assert text.startswith("ideal_grasp: completed") and "claims" in text
    assert capsys.readouterr().out == ""  # returned, not displayed into the cell
    html = result._repr_html_()
    assert html.startswith("<pre>ideal_grasp: completed") and html.endswith("</pre>")


def test_a_relative_path_from_another_folder_says_where_it_looked(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # a notebook's own folder
    with pytest.raises(api.ConfigError) as info:
        api.load("experiments/ideal_grasp.yaml")
    msg = str(info.value)
    assert msg.startswith("experiments/ideal_grasp.yaml:1:1: error: <root>: no such file")
    assert str(tmp_path) in msg and str(IDEAL) in msg
