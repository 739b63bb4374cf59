"""The FMU is built from source, validates, is cached and rebuilt on change."""

import json
import shutil
import subprocess
import sys
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from plant_fmu import build
from plant_fmu.generate import model_description
from plant_fmu.variables import real_variables


def test_fmpy_validate_finds_no_problems(fmu_file):
    assert validate_fmu(str(fmu_file)) == []


def test_fmpy_validate_cli_reports_no_problems(fmu_file):
    out = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(fmu_file)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "No problems found" in out.stdout


def test_fmu_holds_binary_sources_and_both_interfaces(fmu_file):
    with zipfile.ZipFile(fmu_file) as zf:
        names = set(zf.namelist())
    assert "modelDescription.xml" in names
    assert "binaries/linux64/ReisV15.so" in names
    assert {"sources/v15_model.c", "sources/fmi2_interface.c"} <= names
    md = read_model_description(str(fmu_file))
    assert md.coSimulation is not None and md.modelExchange is not None
    assert md.numberOfEventIndicators == 8
    assert len(md.derivatives) == 13


def test_issue_variable_names_exist(fmu_file):
    md = read_model_description(str(fmu_file))
    names = {v.name: v for v in md.modelVariables}
    for k in (1, 2, 3):
        for base in ("servo_voltage", "force_ext"):
            assert names[f"{base}[{k}]"].causality == "input"
        for base in ("q_start", "qd_start"):
            assert names[f"{base}[{k}]"].causality == "parameter"
        for base in ("q", "qd", "motor_angle", "motor_speed", "current", "energy", "tip_position"):
            assert names[f"{base}[{k}]"].causality == "output"
    for name in ("energy_total", "energy_dissipated", "overcurrent", "brake_engaged"):
        assert names[name].causality == "output"
    assert names["servo_enable"].causality == "input" and names["servo_enable"].type == "Boolean"
    assert names["improved_friction"].causality == "parameter"
    assert names["step_size"].causality == "parameter"


def test_cached_build_is_reused_and_rebuilt_when_sources_change(tmp_path, monkeypatch):
    monkeypatch.setenv("V15HIL_BUILD_DIR", str(tmp_path))
    first = build.build_fmu()
    mtime = first.stat().st_mtime_ns
    guid = read_model_description(str(first)).guid
    assert build.build_fmu() == first and first.stat().st_mtime_ns == mtime  # cache hit
    c_copy = tmp_path / "c"
    shutil.copytree(build.C_DIR, c_copy)
    (c_copy / "v15_model.c").write_text((c_copy / "v15_model.c").read_text() + "\n/* edit */\n")
    monkeypatch.setattr(build, "C_DIR", c_copy)
    second = build.build_fmu()
    assert second.stat().st_mtime_ns != mtime
    assert read_model_description(str(second)).guid != guid
    assert validate_fmu(str(second)) == []


def test_model_description_guid_follows_sources():
    assert model_description("a") != model_description("b")


def test_cli_prints_json_path(fmu_file):
    out = subprocess.run([sys.executable, "-m", "v15hil.cli", "fmu", "build", "--json"],
                         capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == {"fmu": str(fmu_file)}


def test_compile_error_is_reported_and_leaves_no_fmu(tmp_path, monkeypatch):
    monkeypatch.setenv("V15HIL_BUILD_DIR", str(tmp_path))
    c_copy = tmp_path / "c"
    shutil.copytree(build.C_DIR, c_copy)
    (c_copy / "v15_model.c").write_text("this is not C;\n")
    monkeypatch.setattr(build, "C_DIR", c_copy)
    with pytest.raises(build.BuildError, match="C build failed"):
        build.build_fmu()
    assert not (tmp_path / "ReisV15.fmu").exists()


def test_contiguous_arrays_are_checked():
    # the C code indexes VR_<name>_1 + offset: the table guarantees contiguity
    names = [v.name.split("[")[0] for v in real_variables()]
    for base in set(names):
        idx = [i for i, n in enumerate(names) if n == base]
        assert idx == list(range(idx[0], idx[0] + len(idx))), base
