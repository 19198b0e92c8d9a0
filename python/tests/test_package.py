"""`pip install ./python` works alone, in a fresh venv outside the repository: `mdca-tools
--help` with the base install (no h5py, no matplotlib), then the reader API and a command on
a quick run with the `[analysis]` extra. Needs network access to PyPI (numpy, scipy, h5py).
"""

import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MDCA = Path(os.environ.get("MDCA_BIN", REPO / "target" / "release" / "mdca"))


def run(cmd, **kw):
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert p.returncode == 0, f"{cmd} failed:\n{p.stdout}\n{p.stderr}"
    return p


def test_pip_install_in_a_fresh_venv(tmp_path):
    if not MDCA.exists():
        if "MDCA_BIN" in os.environ:
            pytest.fail(f"MDCA_BIN={MDCA} does not exist")
        pytest.skip(f"mdca binary not found at {MDCA}")
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True, system_site_packages=False).create(env_dir)
    py = env_dir / "bin" / "python"
    # A copy of the package only: nothing of the repository is on the path.
    src = tmp_path / "src"
    shutil.copytree(REPO / "python", src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__", "tests"))
    outside = tmp_path / "work"
    outside.mkdir()
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    clean["PATH"] = f"{env_dir / 'bin'}:{clean.get('PATH', '')}"
    pip = [py, "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    run(pip + [src], cwd=outside, env=clean)
    help_text = run([env_dir / "bin" / "mdca-tools", "--help"], cwd=outside, env=clean).stdout
    assert "figures" in help_text and "check-h5md" in help_text
    for command in ("figures", "validation", "plot-plane", "traces"):
        r = run([env_dir / "bin" / "mdca-tools", command, "--help"], cwd=outside, env=clean)
        assert "usage" in r.stdout.lower()
    no_h5py = subprocess.run([py, "-c", "import h5py"], capture_output=True, cwd=outside, env=clean)
    assert no_h5py.returncode != 0, "the base install pulled in h5py"

    run(pip + [f"{src}[analysis]"], cwd=outside, env=clean)
    h5 = outside / "quick.h5"
    run([MDCA, "run", REPO / "scenarios/quick.toml", "-o", h5, "--quiet"], cwd=outside)
    probe = (
        "import mdca_tools, sys\n"
        f"run = mdca_tools.open({str(h5)!r})\n"
        "f = run.frame_at(run.times[-1])\n"
        "v = f['velocity']\n"
        "assert v.unit == 'm s-1' and v.value.shape == (run.n_automata, 3), v\n"
        "assert run.observables['total_energy'].unit == 'J'\n"
        "print(len(run.times), run.status, mdca_tools.__file__)\n"
    )
    out = run([py, "-c", probe], cwd=outside, env=clean).stdout.split()
    assert out[0] == "17" and out[1] == "completed"
    assert str(env_dir) in out[2], f"mdca_tools came from {out[2]}, not the venv"
    check = run([env_dir / "bin" / "mdca-tools", "check-h5md", h5], cwd=outside, env=clean)
    assert "conforms to H5MD 1.1" in check.stdout
