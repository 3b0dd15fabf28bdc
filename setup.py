"""What pyproject.toml cannot say: a wheel carries the checkout's ``frontend/`` and
``sample_sessions/`` inside the package, as ``kneetrack/_frontend/`` and
``kneetrack/_sample_sessions/``, so an installed ``kneetrack serve`` has its dashboard and
``kneetrack demo`` its sample session. The folders stay where they are in the repository;
an editable install (``pip install -e .``) copies nothing and uses them in place.
``kneetrack.service.settings.shipped_dir`` finds them either way."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
SHIPPED = {"frontend": "_frontend", "sample_sessions": "_sample_sessions"}  # repo folder -> name in kneetrack/


class build_py_with_shipped_dirs(build_py):
    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return
        for source, name in SHIPPED.items():
            target = Path(self.build_lib) / "kneetrack" / name
            shutil.rmtree(target, ignore_errors=True)  # no file left over from an earlier build
            shutil.copytree(ROOT / source, target, ignore=shutil.ignore_patterns("__pycache__", ".*"))


setup(cmdclass={"build_py": build_py_with_shipped_dirs})
