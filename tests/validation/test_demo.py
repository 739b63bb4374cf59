"""``v15 demo``: the main job's pipeline into one folder (the smoke planning
profile and the in-process engine keep the test to seconds; ``make demo``
runs the quick profile on the four processes)."""

from __future__ import annotations

from v15hil.demo import run_demo


def test_demo_writes_everything_into_one_folder(tmp_path, capsys):
    out = tmp_path / "demo"
    report = run_demo(out, profile="smoke", engine="inprocess", workers=1)
    assert report.out_dir == str(out)
    err = capsys.readouterr().err
    assert "planning three-stage time domain" in err and "executing phase space" in err
    for sub in ("setpoints", "recordings", "plots"):
        assert len(list((out / sub).iterdir())) >= 4
    assert (out / "report.md").read_text().startswith("| trajectory |")
    assert [r["trajectory"] for r in report.rows()][0] == "initial"
    # the loop: the same trajectories on the mismatch truth, identified, replanned
    loop = report.loop
    assert loop.truth == "mismatch" and loop.identification is not None
    assert loop.identification.fit_ok
    rows = loop.rows()
    assert [r["trajectory"] for r in rows][-2:] == ["phase space, identified model",
                                                    "phase space, truth model"]
    # the regret of the identified plan: planned on the truth itself, both measured
    assert loop.regret_pct() is not None and abs(loop.regret_pct()) < 10.0
    assert [r["setpoints"] for r in rows[:4]] == [r["setpoints"] for r in report.rows()]
    for r in rows:
        assert r["measured_energy_J"] > 0 and r["identified_model_energy_J"] > 0
        assert r["identified_fit_ok"] is True
    # the identified model predicts what the mismatch robot measures
    assert abs(rows[0]["identified_difference_pct"]) < 2.0 < rows[0]["difference_pct"]
    assert "phase space, identified model" in (out / "report-2.md").read_text()
    assert (out / "identify" / "robot.toml").exists()
