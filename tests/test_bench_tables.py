"""The docs' benchmark tables are rendered from bench/records/*.json (tools/bench_tables.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import bench_tables  # noqa: E402

RECORDS = sorted((ROOT / "bench" / "records").glob("*.json"))
PAGES = bench_tables.pages()


def _markers():
    return [(page, m["spec"]) for page in PAGES for m in bench_tables.MARKER.finditer(page.read_text())]


def test_there_are_records_and_markers():
    assert RECORDS, "no bench/records/*.json"
    assert _markers(), "no <!-- bench: NAME --> marker in README.md or docs/*.md"


@pytest.mark.parametrize("path", RECORDS, ids=lambda p: p.stem)
def test_record_parses_and_has_the_required_keys(path):
    rec = json.loads(path.read_text())
    for key in bench_tables.REQUIRED:
        assert key in rec, f"{path.name} has no {key!r}"
    assert rec["name"] == path.stem
    assert rec["command"].startswith("python bench/")
    for key in ("platform", "cpu", "cores", "load_start", "load_end"):
        assert key in rec["machine"], f"{path.name}: machine has no {key!r}"
    for key in ("python", "gravsym", "numpy", "sympy"):
        assert key in rec["versions"], f"{path.name}: versions has no {key!r}"
    for name, fig in rec["figures"].items():
        if isinstance(fig, dict) and "columns" in fig:
            assert all(len(r) == len(fig["columns"]) for r in fig["rows"]), f"{path.name}: {name} has ragged rows"
    # deterministic: the file is what the writer's settings give
    assert path.read_text() == json.dumps(rec, indent=1, sort_keys=True) + "\n"


@pytest.mark.parametrize("page,spec", _markers(), ids=lambda x: x if isinstance(x, str) else x.name)
def test_marker_renders_from_an_existing_record(page, spec):
    bench_tables.render(spec)  # raises RecordError when the record or its table is missing


def test_pages_equal_their_rendering():
    res = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "bench_tables.py"), "--check"], capture_output=True, text=True, cwd=ROOT
    )
    assert res.returncode == 0, res.stderr
