"""benchmarks/report.py: each benchmark's outcome on its own line, whatever the others do.

Runs the real report command as a subprocess on a folder of small benchmark scripts that use
the real ``benchmarks/_common.py``: one that reports figures (one meeting its target, one
missing it), one that needs a package that is not installed, one that cannot run here and
says so (exit status 3), one that exits with an error, one
that hangs past the timeout and one that prints no JSON.
"""

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
REPORT = REPO_ROOT / "benchmarks" / "report.py"

SCRIPTS = {
    "fast.py": """
        import sys, time
        sys.path.insert(0, __import__('os').path.dirname(__file__))
        from _common import figure, report
        report([figure("sleep 1 ms", lambda: time.sleep(0.001), runs=5, target=500.0),
                figure("sleep 20 ms", lambda: time.sleep(0.02), runs=3, target=1.0,
                       note="misses on purpose")])
        """,
    "needs_opensim.py": "import opensim_package_that_is_absent\n",
    "needs_browser.py": ("import sys\nprint('not run: /usr/bin/chromium not found', "
                         "file=sys.stderr)\nsys.exit(3)\n"),
    "broken.py": "import sys\nsys.exit('error: Input_data/Raw_EMG.mat: variable EMG missing')\n",
    "hangs.py": "import time\ntime.sleep(60)\n",
    "silent.py": "print('no figures here')\n",
}


@pytest.fixture
def benchmark_dir(tmp_path):
    shutil.copy(REPO_ROOT / "benchmarks" / "_common.py", tmp_path / "_common.py")
    for name, body in SCRIPTS.items():
        (tmp_path / name).write_text(textwrap.dedent(body))
    return tmp_path


def run_report(benchmark_dir, *args):
    return subprocess.run([sys.executable, str(REPORT), "--benchmarks-dir", str(benchmark_dir),
                           "--timeout", "5", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_report_lists_every_outcome(benchmark_dir):
    result = run_report(benchmark_dir)
    lines = result.stdout.splitlines()

    assert result.returncode == 1, result.stderr      # broken, hangs and silent failed
    assert lines[0].startswith("machine: ") and " cores" in lines[0]
    sleep_1ms = next(line for line in lines if "sleep 1 ms" in line)
    assert "median" in sleep_1ms and "spread" in sleep_1ms and "(5 runs)" in sleep_1ms
    assert sleep_1ms.endswith("target < 500 ms: met")
    assert "target < 1 ms: MISSED  [misses on purpose]" in result.stdout
    assert ("needs_opensim.py: not run: needs the opensim_package_that_is_absent package"
            in result.stdout)
    assert "needs_browser.py: not run: /usr/bin/chromium not found" in result.stdout
    assert ("broken.py: FAILED: exit code 1: error: Input_data/Raw_EMG.mat: variable EMG "
            "missing") in result.stdout
    assert "hangs.py: FAILED: timed out after 5 s" in result.stdout
    assert "silent.py: FAILED: did not print a JSON list of figures" in result.stdout
    assert ("2 figures from 1 scripts; 1 of 2 targets met, 1 MISSED; "
            "2 not run (missing dependency), 3 failed") in lines
    busy = [line for line in lines if line.startswith("warning: the load average")]
    assert busy == [] or lines[-1] == busy[0]     # said last, only when the machine was busy


@pytest.mark.slow
def test_report_json_and_only(benchmark_dir):
    result = run_report(benchmark_dir, "--only", "fast", "needs_opensim", "--json")

    assert result.returncode == 0, result.stderr      # a missing optional package is no failure
    report = json.loads(result.stdout)
    assert report["cores"] >= 1
    outcomes = {script["script"]: script for script in report["scripts"]}
    assert set(outcomes) == {"fast.py", "needs_opensim.py"}
    assert [f["meets_target"] for f in outcomes["fast.py"]["figures"]] == [True, False]
    assert outcomes["needs_opensim.py"]["status"] == "missing dependency"


def test_report_rejects_an_unknown_benchmark(benchmark_dir):
    result = run_report(benchmark_dir, "--only", "nonexistent")
    assert result.returncode != 0
    assert "no benchmark named nonexistent.py" in result.stderr


@pytest.mark.slow
def test_the_hub_benchmark_runs_only_with_its_flag(tmp_path):
    shutil.copy(REPO_ROOT / "benchmarks" / "_common.py", tmp_path / "_common.py")
    (tmp_path / "hub_load.py").write_text(textwrap.dedent(SCRIPTS["fast.py"]))
    left_out = run_report(tmp_path)
    assert "hub_load.py: left out (slow): --hub runs it" in left_out.stdout.splitlines()
    assert "sleep 1 ms" not in left_out.stdout
    for flag in ("--hub", "--only"):
        ran = run_report(tmp_path, *([flag] if flag == "--hub" else [flag, "hub_load"]))
        assert "left out" not in ran.stdout and "sleep 1 ms" in ran.stdout, flag
