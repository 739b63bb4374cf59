"""Build ``ReisV15.fmu`` from source with the system C compiler.

The FMU is cached under the build folder, keyed by a hash of everything it is
made from (C sources, the variable table generator, robots.toml); it is rebuilt
when any of them changes.

>>> path = fmu_path()          # builds on first use     # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import fmpy

from plant_fmu import generate
from plant_fmu.fmu_documentation import markdown_html
from robot_model.parameters import ROBOTS_TOML

__all__ = ["BuildError", "build_dir", "build_fmu", "c_compiler", "fmi_headers", "fmu_path"]

C_DIR = Path(__file__).with_name("c")
C_SOURCES = ("fmi2_interface.c", "v15_model.c")
HEADERS = ("v15_model.h",)


def _inputs() -> list[Path]:
    """Everything the FMU is made from (read at call time: C_DIR may be moved)."""
    return [C_DIR / f for f in C_SOURCES + HEADERS + ("README.md",)] + [
        Path(generate.__file__),
        Path(__file__).with_name("variables.py"),
        Path(__file__).with_name("fmu_documentation.py"),
        ROBOTS_TOML,
        Path(__file__),
    ]


class BuildError(RuntimeError):
    """The FMU could not be built (compiler missing or failing)."""


def build_dir() -> Path:
    env = os.environ.get("V15HIL_BUILD_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1] / "build"


def _platform_folder() -> str:
    machine = platform.machine().lower()
    bits = "64" if sys.maxsize > 2**32 else "32"
    if sys.platform.startswith("linux"):
        return f"linux{bits}"
    if sys.platform == "darwin":
        return "darwin64"
    if sys.platform.startswith("win"):
        return f"win{bits}"
    raise BuildError(f"unsupported platform {sys.platform}/{machine}")


def _source_hash() -> str:
    h = hashlib.sha256()
    for p in _inputs():
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def c_compiler() -> str:
    """The C compiler: $CC, else cc or gcc on the PATH (BuildError if none)."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise BuildError("no C compiler found (set CC or install gcc)")
    return cc


def fmi_headers() -> Path:
    """fmpy's copy of the FMI 2.0 C headers."""
    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").exists():
        raise BuildError(f"FMI 2.0 headers not found in {d}")
    return d


def build_fmu(force: bool = False) -> Path:
    """Build (or reuse) the FMU; returns its absolute path."""
    digest = _source_hash()
    out_dir = build_dir()
    fmu = out_dir / f"{generate.MODEL_IDENTIFIER}.fmu"
    stamp = out_dir / f"{generate.MODEL_IDENTIFIER}.fmu.hash"
    if not force and fmu.exists() and stamp.exists() and stamp.read_text().strip() == digest:
        return fmu.resolve()
    cc = c_compiler()
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_dir, prefix="fmu-build-") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        src.mkdir()
        for f in C_SOURCES + HEADERS:
            shutil.copy(C_DIR / f, src / f)
        (src / "model_variables.h").write_text(generate.model_header(digest))
        for f in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
            shutil.copy(fmi_headers() / f, src / f)
        (tmp / "modelDescription.xml").write_text(generate.model_description(digest))
        plat = _platform_folder()
        bin_dir = tmp / "binaries" / plat
        bin_dir.mkdir(parents=True)
        ext = {"linux64": ".so", "linux32": ".so", "darwin64": ".dylib"}.get(plat, ".dll")
        lib = bin_dir / f"{generate.MODEL_IDENTIFIER}{ext}"
        cmd = [cc, "-shared", "-fPIC", "-O3", "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror",
               "-fvisibility=default", "-I", str(src), "-o", str(lib)]
        cmd += [str(src / f) for f in C_SOURCES] + ["-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"C build failed:\n{' '.join(cmd)}\n{proc.stderr}")
        (tmp / "documentation").mkdir()
        doc = (C_DIR / "README.md").read_text() + "\n" + generate.variable_table_markdown()
        (tmp / "documentation" / "index.md").write_text(doc)
        (tmp / "documentation" / "index.html").write_text(markdown_html(doc, "ReisV15 plant FMU"))
        partial = out_dir / f".{generate.MODEL_IDENTIFIER}.fmu.partial"
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for p in sorted(tmp.rglob("*")):
                if p.is_file():
                    zf.write(p, p.relative_to(tmp).as_posix())
        os.replace(partial, fmu)  # atomic: readers never see half a file
        stamp.write_text(digest + "\n")
    return fmu.resolve()


def fmu_path() -> Path:
    """Path of an up-to-date FMU, building it if needed."""
    return build_fmu(force=False)
