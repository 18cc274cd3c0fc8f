"""No tracked file names an absolute path of the machine it was made on (issue 22): code, tests,
reports, logs and the committed LUTs' attributes (binary files are searched as bytes)."""
from __future__ import annotations

import re
import subprocess

import pytest

from valvelut import paths

ROOT = paths.checkout_root()
pytestmark = pytest.mark.skipif(ROOT is None, reason="needs the source checkout")

# a home or work folder of a machine: the root user's home, a user's home (Linux, macOS), the work
# folder of this kind of machine, a Windows user folder; the checkout's own absolute path is added at
# run time.  Written as character classes so that this file does not name them itself.
MACHINE = [rb"/r[o]ot/", rb"/h[o]me/[A-Za-z0-9_.-]+/", rb"/U[s]ers/[A-Za-z0-9_.-]+/", rb"(?<![\w.])/w[o]rk/",
           rb"[A-Z]:\\{1,2}U[s]ers\\{1,2}"]


def tracked() -> list[str]:
    out = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True)
    return [p for p in out.stdout.decode().split("\0") if p]


def test_no_tracked_file_names_a_machine_path():
    pats = [re.compile(p) for p in MACHINE] + [re.compile(re.escape(str(ROOT).encode()))]
    hits = []
    for rel in tracked():
        path = ROOT / rel
        if not path.is_file():
            continue
        data = path.read_bytes()
        for pat in pats:
            m = pat.search(data)
            if m:
                line = data.count(b"\n", 0, m.start()) + 1
                hits.append(f"{rel}:{line}: {data[max(0, m.start() - 30):m.end() + 30]!r}")
                break
    assert not hits, "\n".join(hits[:20])


def test_the_check_finds_a_machine_path():
    pats = [re.compile(p) for p in MACHINE]

    def sep(*parts: str) -> bytes:  # a path joined here, so that no literal machine path is in this file
        return "/".join(("",) + parts).encode()

    for text in (b"see " + sep("home", "alice", "valvelut", "x.csv"), sep("root", "valvelut", "luts", "a.h5"),
                 b" " + sep("work", "main", "cases"), b"C:\\" + b"Users\\bob\\v.toml",
                 b"C:\\\\" + b"Users\\\\bob"):
        assert any(p.search(text) for p in pats), text
    assert not any(p.search(b"results/reference_prv/reference_prv.h5 ../shared/DESIGN.md") for p in pats)
