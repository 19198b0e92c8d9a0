"""The tools start without their extras: `--help` of every command works when h5py and
matplotlib cannot be imported (a base `pip install ./python`)."""

import os
import pathlib
import subprocess
import sys

import pytest

from mdca_tools.cli import COMMANDS

BLOCK = (
    "import sys; sys.modules['h5py'] = None; sys.modules['matplotlib'] = None; "
    "sys.modules['matplotlib.pyplot'] = None; "
    "from mdca_tools.cli import main; sys.exit(main(sys.argv[1:]))"
)


# The package's folder, wherever pytest was started from.
ENV = {**os.environ, "PYTHONPATH": str(pathlib.Path(__file__).resolve().parents[1])}


def run(*args):
    return subprocess.run(
        [sys.executable, "-c", BLOCK, *args], capture_output=True, text=True, env=ENV
    )


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_works_without_h5py_and_matplotlib(command):
    r = run(command, "--help")
    assert r.returncode == 0, r.stderr
    assert "usage" in r.stdout.lower(), r.stdout


def test_the_blocked_imports_are_really_blocked():
    blocked = BLOCK.replace("from mdca_tools", "import h5py; from mdca_tools")
    r = subprocess.run(
        [sys.executable, "-c", blocked], capture_output=True, text=True, env=ENV
    )
    assert r.returncode != 0 and "h5py" in r.stderr, r.stderr


def test_unknown_command_and_bare_help():
    assert run("nonsense").returncode == 2
    r = run()
    assert r.returncode == 0 and "figures" in r.stdout
