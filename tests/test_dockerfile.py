"""The Dockerfile's commands work when run directly (there is no Docker engine here).

The Dockerfile is parsed, and its steps are replayed on this machine with the image's
folders mapped into a temporary directory: the COPY lines (minus .dockerignore), the
virtualenv and the install of the project, then the CMD with the image's environment on
an empty data folder, and the HEALTHCHECK command against the running server. To stay
fast the install reuses the dependencies of the main install (which proves the
dependency install of the same pyproject), so only the project itself is installed.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
from security.serving import free_port, running_server

REPO = Path(__file__).resolve().parents[1]
# The folders the image uses, where they start a path (not inside a longer one).
IMAGE_PATHS = re.compile(r"(?<![\w.-])(/opt/venv|/srv/teachlab|/data|/tmp)(?![\w.-])")
DOCKERFILE = REPO / "Dockerfile"


@dataclass(frozen=True)
class Instruction:
    keyword: str
    argument: str


def parse(text: str) -> list[list[Instruction]]:
    """The Dockerfile's stages, each a list of instructions (continuations joined)."""
    stages: list[list[Instruction]] = []
    logical = ""
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if stripped.endswith("\\"):
            logical += stripped[:-1] + " "
            continue
        logical += stripped
        keyword, _, argument = logical.partition(" ")
        logical = ""
        if keyword.upper() == "FROM":
            stages.append([])
        stages[-1].append(Instruction(keyword.upper(), argument.strip()))
    return stages


STAGES = parse(DOCKERFILE.read_text())
BUILD, FINAL = STAGES[0], STAGES[-1]


def _all(stage: list[Instruction], keyword: str) -> list[str]:
    return [i.argument for i in stage if i.keyword == keyword]


def _one(stage: list[Instruction], keyword: str) -> str:
    (argument,) = _all(stage, keyword)[-1:]
    return argument


def _environment(stage: list[Instruction]) -> dict[str, str]:
    env: dict[str, str] = {}
    for argument in _all(stage, "ENV"):
        for pair in shlex.split(argument):
            name, _, value = pair.partition("=")
            env[name] = value
    return env


def _exec_form(argument: str) -> list[str]:
    return json.loads(argument)


def test_a_small_image_run_by_a_non_root_user_with_the_data_on_a_volume() -> None:
    assert all(_all(stage, "FROM")[0].split()[0] == "python:3.11-slim" for stage in STAGES)
    # Build tools stay in the build stage: the final one installs nothing.
    assert not any("pip install" in run or "apt-get" in run for run in _all(FINAL, "RUN"))
    assert all("--no-cache-dir" in run for run in _all(BUILD, "RUN") if "pip install" in run)
    user = _one(FINAL, "USER")
    assert user not in {"root", "0"} and "useradd" in " ".join(_all(FINAL, "RUN"))
    assert [i.keyword for i in FINAL].index("USER") < [i.keyword for i in FINAL].index("CMD")
    assert _one(FINAL, "VOLUME") == "/data"
    assert _environment(FINAL)["TEACHLAB_DATABASE_URL"] == "sqlite:////data/teachlab.db"
    assert _one(FINAL, "EXPOSE") == "8000"
    assert _exec_form(_one(FINAL, "CMD")) == ["teachlab", "serve", "--host", "0.0.0.0"]
    assert "/healthz" in _one(FINAL, "HEALTHCHECK") and "curl" not in _one(FINAL, "HEALTHCHECK")


class ImageRoot:
    """The image's absolute paths, mapped into a temporary folder on this machine."""

    def __init__(self, root: Path) -> None:
        self.root = root

    def path(self, image_path: str) -> Path:
        return self.root / image_path.lstrip("/")

    def rewrite(self, text: str) -> str:
        """``text`` with every image path that starts a path replaced by its mapping."""
        return IMAGE_PATHS.sub(lambda match: str(self.path(match.group(0))), text)


def _ignored_patterns() -> list[str]:
    lines = (REPO / ".dockerignore").read_text().splitlines()
    return [line.removeprefix("**/") for line in lines if line and not line.startswith("#")]


def _replay_build(image: ImageRoot) -> Path:
    """COPY and RUN of the build stage; returns the WORKDIR (the installed source)."""
    workdir = image.path(_one(BUILD, "WORKDIR"))
    workdir.mkdir(parents=True)
    ignore = shutil.ignore_patterns(*_ignored_patterns())
    for instruction in BUILD:
        if instruction.keyword == "COPY":
            *sources, destination = shlex.split(instruction.argument)
            target = (workdir / destination).resolve()
            for source in sources:
                if (REPO / source).is_dir():
                    shutil.copytree(REPO / source, target, ignore=ignore)
                else:
                    target.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(REPO / source, target / source)
        elif instruction.keyword == "RUN":
            command = image.rewrite(instruction.argument)
            if command.startswith("python -m venv"):
                subprocess.run(
                    [sys.executable, "-m", "venv", *shlex.split(command)[3:]], check=True
                )
                _reuse_installed_dependencies(image.path("/opt/venv"))
            else:
                # The dependencies are those of the main install; only the project is new.
                subprocess.run(f"{command} --no-deps --quiet", shell=True, cwd=workdir, check=True)
    return workdir


def _reuse_installed_dependencies(venv: Path) -> None:
    (site,) = venv.glob("lib/python*/site-packages")
    (site / "main-install-dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")


def _final_environment(image: ImageRoot, port: int) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("TEACHLAB_")}
    for name, value in _environment(FINAL).items():
        env[name] = image.rewrite(value.replace("$PATH", os.environ["PATH"]))
    env["TEACHLAB_PORT"] = str(port)  # the image's 8000 may be taken here
    return env


@pytest.mark.slow
def test_the_dockerfile_installs_and_serves_the_study(tmp_path: Path) -> None:
    image = ImageRoot(tmp_path / "image")
    workdir = _replay_build(image)
    image.path("/data").mkdir()
    port = free_port()
    env = _final_environment(image, port)

    which = subprocess.run(
        ["python", "-c", "import app; print(app.__file__)"],
        cwd=workdir,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert Path(which.stdout.strip()).is_relative_to(workdir)  # the image's copy, not ours

    command = _exec_form(_one(FINAL, "CMD"))
    healthcheck = image.rewrite(_one(FINAL, "HEALTHCHECK").split(" CMD ", 1)[1])
    with running_server(command, port=port, cwd=workdir, env=env, logs=tmp_path / "logs") as run:
        assert subprocess.run(healthcheck, shell=True, env=env).returncode == 0
        consent = httpx.get(run.base_url + "/")
        assert consent.status_code == 200 and "consent" in consent.text.lower()  # templates
        assert httpx.get(run.base_url + "/static/js/api.js").status_code == 200  # static
        enrolled = httpx.post(run.base_url + "/api/participants", json={"consent": True})
        assert enrolled.status_code == 201  # migrations ran on the volume's database
    assert (image.path("/data") / "teachlab.db").exists()
    assert (image.path("/data") / "teachlab-admin-token").exists()
    assert "/admin/login?token=" in run.stdout.read_text()  # the first start's sign-in link
    # With the server gone the same check fails, so the image is reported unhealthy.
    assert subprocess.run(healthcheck, shell=True, env=env).returncode != 0
