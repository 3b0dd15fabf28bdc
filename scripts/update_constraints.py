"""Write constraints.txt: the exact version of every package kneetrack needs (its dependencies,
the postgres and test extras, and what those need in turn), as installed in the running
environment. The Docker image and scripts/_env.sh install with ``pip install -c constraints.txt``.

    .venv/bin/python scripts/update_constraints.py     # after changing pyproject.toml's dependencies
"""

from __future__ import annotations

import re
import sys
from importlib import metadata
from pathlib import Path

import tomllib
from packaging.markers import default_environment
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
EXTRAS = ("postgres", "test")


def _canon(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def closure(requirements: list[str]) -> dict[str, str]:
    """{canonical name: installed version} of ``requirements`` and everything they require."""
    env = default_environment()
    todo = [(Requirement(r), "") for r in requirements]
    seen: dict[str, str] = {}
    while todo:
        req, extra = todo.pop()
        if req.marker is not None and not req.marker.evaluate({**env, "extra": extra}):
            continue
        name = _canon(req.name)
        try:
            dist = metadata.distribution(req.name)
        except metadata.PackageNotFoundError:
            sys.exit(f"{req.name} is required but not installed here; install kneetrack[{','.join(EXTRAS)}] first")
        wanted = set(req.extras)
        if name in seen and not wanted:
            continue
        seen[name] = dist.version
        for sub in dist.requires or []:
            sub_req = Requirement(sub)
            if sub_req.marker is None or "extra" not in str(sub_req.marker):
                todo.append((sub_req, ""))
            else:
                todo.extend((sub_req, e) for e in wanted)
    return seen


def main() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra in EXTRAS:
        reqs += project["optional-dependencies"][extra]
    pins = closure(reqs)
    lines = [f"{name}=={version}" for name, version in sorted(pins.items())]
    header = ("# Exact versions of kneetrack's dependencies (and theirs) for a deployment and CI: "
              "pip install -c constraints.txt ...\n# Written by scripts/update_constraints.py from a "
              f"working environment (Python {sys.version_info.major}.{sys.version_info.minor}); "
              "regenerate it after changing pyproject.toml.\n")
    (ROOT / "constraints.txt").write_text(header + "\n".join(lines) + "\n")
    print(f"constraints.txt: {len(lines)} packages")


if __name__ == "__main__":
    main()
