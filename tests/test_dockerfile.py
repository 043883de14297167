"""The Dockerfile's commands work when run directly (there is no Docker engine here).

The Dockerfile is parsed, and its steps are replayed on this machine with the image's
folders mapped into a temporary directory: the COPY lines (minus .dockerignore), the
virtualenv and the locked install (`uv sync --locked`, for real, from uv's cache that the
main install filled, so it takes seconds and no download), then the CMD with the image's
environment on an empty data folder, and the HEALTHCHECK command against the running
server. The one step not replayed is pip's install of uv itself into the build image's
Python: the test's own venv has the same locked uv (scripts/sync-venv installs it with
the same line), and the step's line is checked instead.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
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
    # Everything comes from the lock: pip installs only the locked, hash-checked uv.
    installs = [run for run in _all(BUILD, "RUN") if "pip install" in run or "uv " in run]
    assert all("--require-hashes" in run for run in installs if "pip install" in run)
    assert [run for run in installs if "uv sync" in run] and all(
        "--locked" in run for run in installs if "uv sync" in run
    )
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
    """COPY, ENV and RUN of the build stage; returns the WORKDIR (the installed source)."""
    workdir = image.path(_one(BUILD, "WORKDIR"))
    workdir.mkdir(parents=True)
    ignore = shutil.ignore_patterns(*_ignored_patterns())
    env = dict(os.environ)
    for instruction in BUILD:
        if instruction.keyword == "COPY":
            *sources, destination = shlex.split(instruction.argument)
            target = (workdir / destination).resolve()
            for source in sources:
                if (REPO / source).is_dir():
                    shutil.copytree(REPO / source, target, ignore=ignore)
                else:
                    (target / Path(source).name).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(REPO / source, target / Path(source).name)
        elif instruction.keyword == "ENV":
            for pair in shlex.split(instruction.argument):
                name, _, value = pair.partition("=")
                env[name] = image.rewrite(value)
        elif instruction.keyword == "RUN":
            _replay_run(image.rewrite(instruction.argument), workdir, env)
    return workdir


def _replay_run(command: str, workdir: Path, env: dict[str, str]) -> None:
    """One RUN of the build stage, on this machine."""
    if "pip install" in command:
        # uv into the build image's own Python: here the test's venv has it already, from
        # the same hash-checked line (scripts/sync-venv), which must name the locked uv.
        wanted, _, _ = command.partition(" > ")
        line = subprocess.run(
            shlex.split(wanted), cwd=workdir, capture_output=True, text=True, check=True
        ).stdout
        installed = subprocess.run(
            [str(Path(sys.executable).with_name("uv")), "--version"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()[1]
        assert line.startswith(f"uv=={installed} --hash=sha256:"), line
        return
    if command.startswith("python -m venv"):
        subprocess.run([sys.executable, "-m", "venv", *shlex.split(command)[3:]], check=True)
        return
    assert command.startswith("uv sync"), command
    # From the cache the main install filled, linked rather than copied: the same files,
    # in seconds and with no download (the image copies them, having no cache to link to).
    replay_env = {k: v for k, v in env.items() if k not in {"UV_NO_CACHE", "UV_LINK_MODE"}}
    replay_env["UV_OFFLINE"] = "1"
    uv = str(Path(sys.executable).with_name("uv"))
    subprocess.run(
        [uv, *shlex.split(command)[1:], "--quiet"], cwd=workdir, env=replay_env, check=True
    )


def _final_environment(image: ImageRoot, port: int) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("TEACHLAB_")}
    for name, value in _environment(FINAL).items():
        env[name] = image.rewrite(value.replace("$PATH", os.environ["PATH"]))
    env["TEACHLAB_PORT"] = str(port)  # the image's 8000 may be taken here
    return env


@pytest.mark.slow
@pytest.mark.process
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
