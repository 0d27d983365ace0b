"""scripts/setup refuses a machine it cannot work on with one clear sentence, not a traceback.

Each case runs the real script on a copy of the repository's scripts/ and requirements/
(without a .venv), with the environment changed to lack one thing.
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def repo_copy(tmp_path):
    for part in ("scripts", "requirements"):
        shutil.copytree(ROOT / part, tmp_path / part)
    (tmp_path / "msgs").mkdir()
    (tmp_path / "src").mkdir()
    return tmp_path


def run_setup(repo: Path, env: dict, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(repo / "scripts" / "setup")], capture_output=True, text=True,
                          env=env, timeout=timeout, cwd=repo)


def clean_env(**changes) -> dict:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("AMENT", "COLCON", "ROS", "VIRTUAL_ENV", "_ROS", "PYTHONPATH",
                                "LD_LIBRARY_PATH", "CMAKE_PREFIX"))}
    env["PATH"] = ":".join(p for p in env["PATH"].split(":") if ".venv" not in p)
    env["FTC_IGNORE_SYSTEM_ROS"] = "1"
    env.update(changes)
    return env


def one_sentence(stderr: str) -> str:
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


def _other_python() -> str | None:
    """A Python that is neither 3.11 nor 3.12, if this machine has one."""
    import glob
    for cand in ["python3.10", "python3.9", "python3.13", *sorted(glob.glob("/root/.pyenv/versions/3.1[03]*/bin/python3"))]:
        path = shutil.which(cand) if "/" not in cand else cand
        if path and subprocess.run([path, "-c", "import sys; sys.exit(sys.version_info[:2] in ((3, 11), (3, 12)))"],
                                   capture_output=True).returncode == 0:
            return path
    return None


def test_unsupported_python_is_named(repo_copy):
    other = _other_python()
    if other is None:
        pytest.skip("no Python other than 3.11/3.12 on this machine to try")
    result = run_setup(repo_copy, clean_env(FTC_PYTHON=other))
    assert result.returncode == 1
    line = one_sentence(result.stderr)
    assert "3.11 or 3.12" in line and "found: Python 3." in line
    assert not (repo_copy / ".venv").exists()


def test_missing_compiler_is_named(repo_copy, tmp_path):
    # a PATH where everything but the C++ compiler and cmake can be found
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in ("bash", "sha256sum", "cut", "sort", "xargs", "find", "cat", "date", "awk",
                 "dirname", "python3.11", "make", "sed", "grep", "mkdir", "rm", "touch"):
        found = shutil.which(tool)
        if found:
            (bin_dir / tool).symlink_to(found)
    result = run_setup(repo_copy, clean_env(PATH=str(bin_dir)))
    assert result.returncode == 1
    line = one_sentence(result.stderr)
    assert "cmake" in line


def test_no_network_is_named(repo_copy):
    # PyPI unreachable: an index on a closed local port, no local wheel directories
    env = clean_env(PIP_CONFIG_FILE=os.devnull, PIP_INDEX_URL="http://127.0.0.1:9/simple",
                    PIP_EXTRA_INDEX_URL="", PIP_FIND_LINKS="", PIP_CONSTRAINT="",
                    PIP_RETRIES="0", PIP_TIMEOUT="2")
    result = run_setup(repo_copy, env, timeout=300)
    assert result.returncode == 1
    line = one_sentence([ln for ln in result.stderr.splitlines() if not ln.startswith("setup:")] and
                        "\n".join(ln for ln in result.stderr.splitlines() if not ln.startswith("setup:")))
    assert "PyPI" in line and "network" in line
