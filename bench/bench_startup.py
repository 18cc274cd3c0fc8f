"""Start-up time of the command line: `valvelut --help` and an error exit against `python -c pass`.

    .venv/bin/python bench/bench_startup.py [--repeat 15]

Runs each command ``--repeat`` times in subprocesses, interleaved (baseline, help, error, baseline,
...) so that the machine's load affects all three alike, and prints the median wall time of each,
its ratio to the `python -c pass` baseline and the time above it. Target: `valvelut --help` and an
error exit under 0.3 s (building the parser imports no numpy/scipy/h5py: valvelut/cli_args.py).
The console script beside this Python is used when it exists, else `python -m valvelut.cli`.
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

TARGET = 0.3  # s


def valvelut_command() -> list[str]:
    script = Path(sys.executable).parent / "valvelut"
    if script.is_file():
        return [str(script)]
    found = shutil.which("valvelut")
    return [found] if found else [sys.executable, "-m", "valvelut.cli"]


def wall(cmd: list[str], status: int) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t0
    if r.returncode != status:
        raise SystemExit(f"{' '.join(cmd)}: exit {r.returncode}, expected {status}: {r.stderr.strip()[-300:]}")
    return dt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=15, help="runs of each command (default 15)")
    args = ap.parse_args()
    vl = valvelut_command()
    cases = [("python -c pass", [sys.executable, "-c", "pass"], 0),
             ("valvelut --help", vl + ["--help"], 0),
             ("valvelut config --set nosuch.key=1", vl + ["config", "--set", "nosuch.key=1"], 2)]
    for _, cmd, status in cases:  # warm the file cache and the .pyc files
        wall(cmd, status)
    times: dict[str, list[float]] = {name: [] for name, _, _ in cases}
    for _ in range(args.repeat):
        for name, cmd, status in cases:
            times[name].append(wall(cmd, status))
    base = statistics.median(times[cases[0][0]])
    print(f"{'command':40s} {'median':>8s} {'ratio':>6s} {'above base':>10s}   ({args.repeat} runs each, {' '.join(vl)})")
    for name, _, _ in cases:
        med = statistics.median(times[name])
        flag = "" if name == cases[0][0] else ("  ok" if med < TARGET else f"  above the {TARGET:g} s target")
        print(f"{name:40s} {med:7.3f}s {med / base:5.1f}x {med - base:9.3f}s{flag}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
