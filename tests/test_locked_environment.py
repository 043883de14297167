"""The test environment is the lock's: scripts/sync-venv installs uv.lock and stops, naming
the command to run, when pyproject.toml's dependencies changed and the lock was not
refreshed; scripts/locked_requirement.py gives pip the lock's own uv, hash-checked."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
from locked_requirement import requirement  # noqa: E402

LOCKED = {p["name"]: p for p in tomllib.loads((REPO / "uv.lock").read_text())["package"]}


def test_the_lock_pins_the_tools_of_the_gate() -> None:
    """ruff, mypy and the stubs are locked like the rest: a new release of one of them
    reaches the suite only through scripts/upgrade-lock."""
    for name in ("ruff", "mypy", "scipy-stubs", "types-tqdm", "pytest", "uv", "numpy"):
        assert name in LOCKED, name
        assert all(wheel["hash"].startswith("sha256:") for wheel in LOCKED[name]["wheels"])


def test_uvs_requirement_line_names_the_locked_version_and_every_file() -> None:
    line = requirement("uv")
    version = LOCKED["uv"]["version"]
    assert line.startswith(f"uv=={version} --hash=sha256:")
    files = [LOCKED["uv"].get("sdist"), *LOCKED["uv"]["wheels"]]
    assert line.count("--hash=") == len([f for f in files if f])


def test_a_package_the_lock_does_not_hold_is_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="locks no version of 'no-such-package'"):
        requirement("no-such-package")


@pytest.fixture
def project_copy(tmp_path: Path) -> Path:
    """The project's lock, pyproject and scripts, with the real venv's uv and python."""
    for name in ("pyproject.toml", "uv.lock", "README.md"):
        shutil.copy2(REPO / name, tmp_path / name)
    shutil.copytree(REPO / "scripts", tmp_path / "scripts")
    (tmp_path / ".venv" / "bin").mkdir(parents=True)
    for tool in ("python", "uv"):
        (tmp_path / ".venv" / "bin" / tool).symlink_to(Path(sys.executable).with_name(tool))
    return tmp_path


def _sync(project: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("UV_", "VIRTUAL_ENV"))}
    return subprocess.run(
        ["bash", "scripts/sync-venv"], cwd=project, env=env, capture_output=True, text=True
    )


@pytest.mark.process
def test_a_dependency_added_without_a_new_lock_stops_before_any_install(
    project_copy: Path,
) -> None:
    pyproject = project_copy / "pyproject.toml"
    pyproject.write_text(
        pyproject.read_text().replace('"tqdm>=4.66,<5",', '"tqdm>=4.66,<5",\n    "rich>=13",', 1)
    )
    run = _sync(project_copy)
    assert run.returncode == 1
    assert "uv.lock does not match pyproject.toml" in run.stderr
    assert ".venv/bin/uv lock" in run.stderr and "bash scripts/upgrade-lock" in run.stderr
    assert not (project_copy / ".venv" / "lib").exists()  # nothing was installed


@pytest.mark.process
def test_a_changed_range_without_a_new_lock_stops_too(project_copy: Path) -> None:
    pyproject = project_copy / "pyproject.toml"
    text = pyproject.read_text()
    assert '"numpy>=1.26,<3",' in text
    pyproject.write_text(text.replace('"numpy>=1.26,<3",', '"numpy>=1.26,<2.5",', 1))
    run = _sync(project_copy)
    assert run.returncode == 1 and "uv.lock does not match pyproject.toml" in run.stderr
