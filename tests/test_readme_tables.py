"""The documented accuracy tables (docs/accuracy.md, linked from the README's headline table) are
what the benchmarks print (a change to the estimator that moves a number must update them in the
same commit)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TABLES = REPO / "docs" / "accuracy.md"  # where the benchmarks' tables are documented


def _table_rows(text: str) -> list[str]:
    return [line.rstrip() for line in text.splitlines() if line.startswith("| ") and not line.startswith("| ---")]


def _run(script: str, *args: str) -> str:
    out = subprocess.run([sys.executable, str(REPO / "benchmarks" / script), *args], capture_output=True,
                         text=True, cwd=REPO, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def _assert_documented(printed: str) -> None:
    doc = TABLES.read_text(encoding="utf-8")
    rows = _table_rows(printed)
    assert len(rows) >= 3, printed
    # the docs write commands and names in backticks; the benchmark prints them plain
    doc_rows = {line.rstrip().replace("`", "") for line in doc.splitlines()}
    missing = [r for r in rows if r not in doc_rows]
    assert not missing, f"{TABLES.relative_to(REPO)} rows differ from the benchmark's output:\n" + "\n".join(missing)


# (documented table, the benchmark that prints it): simulated, or on the validation data beside the checkout
SIMULATED = {
    "simulator": ("accuracy_simulated.py", "--athletes", "5"),
    "cli": ("accuracy_cli.py",),
    "mid_motion": ("accuracy_simulated.py", "--athletes", "5", "--duration", "40", "--start-in-motion", "10"),
    "bias_drift": ("accuracy_simulated.py", "--athletes", "5", "--bias-drift", "0.3", "0.5"),
    "table": ("accuracy_simulated.py", "--athletes", "5", "--table", "4"),
    "side_check": ("side_check.py",),
    "calibration_check": ("calibration_check.py",),
    "axis_refinement": ("axis_refinement.py",),
    "soft_tissue": ("accuracy_simulated.py", "--athletes", "5", "--tissue-rotation", "1"),
    "drills": ("accuracy_simulated.py", "--athletes", "5", "--drills"),
    "sign_test_simulated": ("sign_test_simulated.py",),
    "sample_timing": ("sample_timing.py",),
    "bilateral": ("accuracy_bilateral_simulated.py",),
}
ON_SHARED_DATA = {"real": "accuracy_real.py", "live_motion_calibration": "live_motion_calibration.py",
                  "sign_test_real": "sign_test_real.py", "sync_offset": "sync_offset.py",
                  "bilateral_real": "accuracy_bilateral_real.py", "bilateral_peaks": "bilateral_peak_diagnostics.py"}


@pytest.mark.slow
@pytest.mark.parametrize("table", SIMULATED)
def test_simulated_table_is_what_the_benchmark_prints(table: str) -> None:
    _assert_documented(_run(*SIMULATED[table]))


@pytest.mark.slow
@pytest.mark.parametrize("table", ON_SHARED_DATA)
def test_real_data_table_is_what_the_benchmark_prints(table: str, shared_data) -> None:
    _assert_documented(_run(ON_SHARED_DATA[table], "--shared", str(shared_data.parent)))


NEWCOMER_DOCS = ("README.md", "docs/accuracy.md", "docs/performance.md", "docs/service.md", "docs/architecture.md",
                 "docs/deployment.md")


def test_readme_is_short_and_keeps_the_two_commands() -> None:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert len(readme) < 12_000, len(readme)
    assert "    bash scripts/demo.sh\n" in readme and "    bash scripts/test.sh\n" in readme


@pytest.mark.parametrize("doc", NEWCOMER_DOCS)
def test_relative_links_resolve(doc: str) -> None:
    path = REPO / doc
    targets = re.findall(r"\]\(([^)\s]+)\)", path.read_text(encoding="utf-8"))
    local = [t.split("#", 1)[0] for t in targets if "://" not in t and not t.startswith(("#", "mailto:"))]
    assert local, doc
    broken = [t for t in local if not (path.parent / t).exists()]
    assert not broken, f"{doc} links to missing files: {broken}"
