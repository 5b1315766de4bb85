"""install.sh checks its prerequisites before it changes anything: a missing or old Python, a
missing npm, and a normal user without sudo who needs an apt package each get one line naming
what to do, exit 1, and leave the checkout untouched.  Run on a copy of install.sh with a PATH
holding only the tools each case has (the real install is scripts/fresh_install.sh's job)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO


def _tools(bin_dir: Path, names, fakes=None):
    bin_dir.mkdir(parents=True, exist_ok=True)
    for n in names:
        os.symlink(shutil.which(n), bin_dir / n)
    for n, text in (fakes or {}).items():
        (bin_dir / n).write_text("#!/bin/sh\n" + text)
        (bin_dir / n).chmod(0o755)


def _run(tmp_path, names, fakes=None, args=()):
    checkout = tmp_path / "checkout"
    (checkout / "web").mkdir(parents=True)
    shutil.copy(REPO / "install.sh", checkout / "install.sh")
    _tools(tmp_path / "bin", ["bash", "dirname", "sed", "ls", *names], fakes)
    proc = subprocess.run(["bash", str(checkout / "install.sh"), *args], capture_output=True, text=True, timeout=60,
                          stdin=subprocess.DEVNULL,
                          env={"PATH": str(tmp_path / "bin"), "HOME": str(tmp_path / "home")})
    lines = proc.stderr.strip().splitlines()
    changed = sorted(p.name for p in checkout.iterdir()) != ["install.sh", "web"] or any((checkout / "web").iterdir())
    return proc, lines, changed


OLD_PYTHON = 'case "$2" in *platform*) echo 3.10.12;; esac; exit 1\n'  # answers like a Python 3.10


@pytest.mark.parametrize("case", ["no python", "old python", "no npm"])
def test_missing_prerequisite_is_one_line_before_any_change(tmp_path, case):
    if case == "no python":
        proc, lines, changed = _run(tmp_path, ["npm", "id"])
        needle = "Python 3.11 or newer is needed and python3 was not found"
    elif case == "old python":
        proc, lines, changed = _run(tmp_path, ["npm", "id"], {"python3": OLD_PYTHON})
        needle = "Python 3.11 or newer is needed; python3 is 3.10.12"
    else:
        os.makedirs(tmp_path / "bin")
        os.symlink(sys.executable, tmp_path / "bin" / "python3")
        proc, lines, changed = _run(tmp_path, ["id"])
        needle = "npm is needed"
    assert proc.returncode == 1 and len(lines) == 1 and lines[0].startswith("install: ") and needle in lines[0], proc.stderr
    assert not changed and proc.stdout == ""


@pytest.mark.parametrize("sudo", [None, "no rights"])
def test_normal_user_without_sudo_is_told_the_exact_apt_command(tmp_path, sudo):
    # a Python 3.11 whose venv module is missing (Debian without python3.11-venv), apt-get present,
    # a normal user (id -u: 1000), and no sudo, or a sudo that refuses without a terminal to ask on
    python = ('if [ "$1" = -m ] && [ "$2" = ensurepip ]; then exit 1; fi\n'
              'case "$2" in *version_info\\[0\\]*) echo 3.11;; *platform*) echo 3.11.2;; esac; exit 0\n')
    fakes = {"python3": python, "apt-get": "exit 0\n", "id": 'echo 1000\n'}
    if sudo:
        fakes["sudo"] = 'echo "sudo: a password is required" >&2; exit 1\n'
    proc, lines, changed = _run(tmp_path, ["npm"], fakes)
    assert proc.returncode == 1 and len(lines) == 1, proc.stderr
    assert lines[0] == ("install: needs root for Debian packages (python3.11-venv); "
                        "run as root: apt-get update && apt-get install -y python3.11-venv")
    assert not changed
