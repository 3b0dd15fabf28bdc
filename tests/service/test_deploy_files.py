"""Dockerfile and constraints (the compose file: test_compose.py). Docker itself is not run here
(no engine on these machines); these checks catch a broken edit of the files."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def test_dockerfile_installs_postgres_extra_and_serves_on_all_interfaces():
    text = (REPO / "Dockerfile").read_text()
    assert '.[postgres]' in text and "HEALTHCHECK" in text and "/health" in text
    assert '"serve", "--host", "0.0.0.0"' in text


def _pinned() -> dict[str, str]:
    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not an exact pin"
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    return pins


def test_constraints_pin_every_dependency_and_extra():
    tomllib = pytest.importorskip("tomllib", reason="Python 3.11+ reads pyproject.toml")

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"]) + [r for extra in ("postgres", "test")
                                            for r in project["optional-dependencies"][extra]]
    pins = _pinned()
    for req in reqs:
        name = re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9._-]+", req).group()).lower()
        assert name in pins, f"{req} is not pinned in constraints.txt (scripts/update_constraints.py)"
    assert {"starlette", "pydantic-core", "llvmlite"} <= set(pins)  # what the dependencies need, too


def test_docker_image_and_ci_install_with_the_constraints():
    docker = (REPO / "Dockerfile").read_text()
    assert "COPY constraints.txt" in docker and 'pip install -c constraints.txt ".[postgres]"' in docker
    assert "pip install -e" not in docker  # the image runs the installed package, not a source checkout
    env = (REPO / "scripts" / "_env.sh").read_text()
    assert "-m pip install -q -c constraints.txt -e" in env
    assert "bash scripts/test.sh" in (REPO / ".ci" / "run").read_text()
    assert "_env.sh" in (REPO / "scripts" / "test.sh").read_text()
