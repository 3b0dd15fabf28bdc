"""The sample session's report as PNG pages for docs/screenshots/ (report-page-N.png): the demo's
sample session loaded into a temporary data folder (as `kneetrack demo` loads it), its report written
by `kneetrack report`, its pages rendered by pdftoppm (Debian's poppler-utils).

    python scripts/report_pages.py [--dpi 70] [--out docs/screenshots]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dpi", type=int, default=70)
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "screenshots")
    args = parser.parse_args()
    if shutil.which("pdftoppm") is None:
        sys.exit("pdftoppm is missing: apt-get install poppler-utils")
    os.environ.setdefault("KNEETRACK_ALLOWED_HOSTS", "testserver")
    from fastapi.testclient import TestClient

    from kneetrack.cli import main as kneetrack
    from kneetrack.service.demo import create_demo_app
    from kneetrack.service.settings import Settings

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        with TestClient(create_demo_app(Settings(data_dir=data, frontend_dir=Path(tmp) / "none"),
                                        samples_dir=REPO / "sample_sessions")):
            pass  # the sample session is loaded and processed at start-up
        pdf = Path(tmp) / "report.pdf"
        if kneetrack(["report", "1", "-o", str(pdf), "--data-dir", str(data)]) != 0:
            return 1
        for old in args.out.glob("report-page-*.png"):
            old.unlink()
        subprocess.run(["pdftoppm", "-r", str(args.dpi), "-png", str(pdf), str(args.out / "report-page")], check=True)
    for page in sorted(args.out.glob("report-page-*.png")):
        print(page.relative_to(REPO) if page.is_relative_to(REPO) else page)
    return 0


if __name__ == "__main__":
    sys.exit(main())
