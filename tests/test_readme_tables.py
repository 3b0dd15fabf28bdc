"""The README's accuracy tables are what the benchmarks print (a change to the estimator that
moves a number must update the README in the same commit)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _table_rows(text: str) -> list[str]:
    return [line.rstrip() for line in text.splitlines() if line.startswith("| ") and not line.startswith("| ---")]


def _run(script: str, *args: str) -> str:
    out = subprocess.run([sys.executable, str(REPO / "benchmarks" / script), *args], capture_output=True,
                         text=True, cwd=REPO, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def _assert_in_readme(printed: str) -> None:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    rows = _table_rows(printed)
    assert len(rows) >= 3, printed
    # the README writes commands and names in backticks; the benchmark prints them plain
    readme_rows = {line.rstrip().replace("`", "") for line in readme.splitlines()}
    missing = [r for r in rows if r not in readme_rows]
    assert not missing, "README rows differ from the benchmark's output:\n" + "\n".join(missing)


@pytest.mark.slow
def test_simulator_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("accuracy_simulated.py", "--athletes", "5"))


@pytest.mark.slow
def test_cli_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("accuracy_cli.py"))


@pytest.mark.slow
def test_real_table_is_what_the_benchmark_prints(shared_data) -> None:
    _assert_in_readme(_run("accuracy_real.py", "--shared", str(shared_data.parent)))


@pytest.mark.slow
def test_mid_motion_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("accuracy_simulated.py", "--athletes", "5", "--duration", "40", "--start-in-motion", "10"))


@pytest.mark.slow
def test_bias_drift_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("accuracy_simulated.py", "--athletes", "5", "--bias-drift", "0.3", "0.5"))


@pytest.mark.slow
def test_live_motion_calibration_table_is_what_the_benchmark_prints(shared_data) -> None:
    _assert_in_readme(_run("live_motion_calibration.py", "--shared", str(shared_data.parent)))


@pytest.mark.slow
def test_table_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("accuracy_simulated.py", "--athletes", "5", "--table", "4"))


@pytest.mark.slow
def test_side_check_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("side_check.py"))


@pytest.mark.slow
def test_calibration_check_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("calibration_check.py"))


@pytest.mark.slow
def test_axis_refinement_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("axis_refinement.py"))


@pytest.mark.slow
def test_soft_tissue_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("accuracy_simulated.py", "--athletes", "5", "--tissue-rotation", "1"))


@pytest.mark.slow
def test_sign_test_simulated_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("sign_test_simulated.py"))


@pytest.mark.slow
def test_sign_test_real_table_is_what_the_benchmark_prints(shared_data) -> None:
    _assert_in_readme(_run("sign_test_real.py", "--shared", str(shared_data.parent)))


@pytest.mark.slow
def test_sample_timing_table_is_what_the_benchmark_prints() -> None:
    _assert_in_readme(_run("sample_timing.py"))
