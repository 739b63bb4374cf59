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
