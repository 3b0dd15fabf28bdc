"""How long the session report takes to make (docs/api.md, "Session report and exports"): the sample
session (as `kneetrack demo` loads it) in a temporary data folder; the time to read its content
(content.gather: the API's answers) and to render the PDF (matplotlib SVG figures + fpdf2), best and
median of ``--repeat`` runs, and the PDF's size and pages.

    python benchmarks/report_render.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    os.environ.setdefault("KNEETRACK_ALLOWED_HOSTS", "testserver")
    from fastapi.testclient import TestClient

    from kneetrack.service.db import session_scope
    from kneetrack.service.demo import create_demo_app
    from kneetrack.service.models import Session
    from kneetrack.service.report import content, pdf
    from kneetrack.service.settings import Settings

    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(data_dir=Path(tmp) / "data", frontend_dir=Path(tmp) / "none")
        with TestClient(create_demo_app(settings, samples_dir=REPO / "sample_sessions")) as c:
            state = c.app.state
            gather_s, render_s = [], []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                with session_scope(state.sessionmaker) as db:
                    report = content.gather(db, state.store, db.get(Session, 1))
                t1 = time.perf_counter()
                data = pdf.render(report, content.today())
                t2 = time.perf_counter()
                gather_s.append(t1 - t0)
                render_s.append(t2 - t1)
    pages = data.count(b"/Type /Page\n") or data.count(b"/Type /Page")
    print(f"sample session: {len(report.parts)} activities, PDF {len(data) / 1024:.0f} kB, ~{pages} pages")
    for name, values in (("content (API answers)", gather_s), ("render (figures + pages)", render_s)):
        print(f"{name:26s} best {min(values):.2f} s, median {statistics.median(values):.2f} s ({args.repeat} runs)")


if __name__ == "__main__":
    main()
