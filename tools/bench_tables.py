"""Render the docs' benchmark tables from the records the bench scripts write.

Every marker pair in README.md and docs/*.md::

    <!-- bench: NAME[:TABLE] -->
    ...
    <!-- /bench -->

gets as its content a Markdown table rendered from ``bench/records/NAME.json`` (the figure
``TABLE`` of its ``figures``, by default the one named ``table``, or the record's only table;
a figure that is a list of lines, such as ``printed``, the script's whole printout, is shown as
a ``text`` block instead), and under it the line "Printed by `COMMAND` on DATE, MACHINE,
load L; gravsym X" from the record.

    python tools/bench_tables.py           # rewrite the pages
    python tools/bench_tables.py --check   # exit 1 naming every stale page and marker
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
RECORDS = ROOT / "bench" / "records"
REQUIRED = ("name", "date", "machine", "versions", "command", "figures")

MARKER = re.compile(
    r"(<!-- bench: (?P<spec>[A-Za-z0-9_.-]+(?::[A-Za-z0-9_.-]+)?) -->\n)(?P<body>.*?)(<!-- /bench -->)", re.S
)


class RecordError(Exception):
    pass


def load_record(name: str) -> dict:
    path = RECORDS / f"{name}.json"
    if not path.is_file():
        raise RecordError(f"no record {path.relative_to(ROOT)}")
    rec = json.loads(path.read_text())
    missing = [k for k in REQUIRED if k not in rec]
    if missing:
        raise RecordError(f"{path.relative_to(ROOT)} has no {', '.join(missing)}")
    return rec


def is_table(x) -> bool:
    return isinstance(x, dict) and isinstance(x.get("columns"), list) and isinstance(x.get("rows"), list)


def is_text(x) -> bool:
    return isinstance(x, list) and all(isinstance(v, str) for v in x)


def pick_table(rec: dict, table: str | None):
    figs = rec["figures"]
    if table is not None:
        t = figs.get(table)
        if not (is_table(t) or is_text(t)):
            raise RecordError(f"bench/records/{rec['name']}.json has no table {table!r}")
        return t
    if is_table(figs.get("table")):
        return figs["table"]
    tables = [v for v in figs.values() if is_table(v)]
    if len(tables) != 1:
        raise RecordError(f"bench/records/{rec['name']}.json has {len(tables)} tables: name one (NAME:TABLE)")
    return tables[0]


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    text = str(v)
    return re.sub(r"(?<!\\)\|", r"\\|", text).replace("\n", " ")


def _numeric(v) -> bool:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return True
    return isinstance(v, str) and re.fullmatch(r"[-+]?[\d,.]+(e[-+]?\d+)?\s*(x|%|ns|us|ms|s)?", v.strip()) is not None


def render_table(t: dict) -> list[str]:
    cols = t["columns"]
    right = [
        bool(t["rows"]) and all(_numeric(r[i]) or r[i] in (None, "-") for r in t["rows"]) for i in range(len(cols))
    ]
    lines = ["| " + " | ".join(_cell(c) for c in cols) + " |"]
    lines.append("| " + " | ".join("---:" if r else "---" for r in right) + " |")
    for row in t["rows"]:
        lines.append("| " + " | ".join(_cell(v) for v in row) + " |")
    return lines


def printed_by(rec: dict) -> str:
    m = rec["machine"]
    date = rec["date"].replace("T", " ")[:16] + " UTC"
    load = m.get("load_start"), m.get("load_end")
    loads = " to ".join(f"{x[0]:.2f}" for x in load if x)
    machine = f"{m.get('cpu', '?')}, {m.get('cores', '?')} cores"
    return (
        f"Printed by `{rec['command']}` on {date}, {machine}, load {loads or '?'}; "
        f"gravsym {rec['versions'].get('gravsym', '?')}"
    )


def render(spec: str) -> str:
    name, _, table = spec.partition(":")
    rec = load_record(name)
    fig = pick_table(rec, table or None)
    if is_text(fig):
        while fig and not fig[0].strip():
            fig = fig[1:]
        while fig and not fig[-1].strip():
            fig = fig[:-1]
    body = ["```text", *fig, "```"] if is_text(fig) else render_table(fig)
    lines = ["", *body, "", printed_by(rec), ""]
    return "\n".join(lines) + "\n"


def process(page: Path) -> tuple[str, list[str], list[str]]:
    """(new text, stale markers, errors) of one page."""
    text = page.read_text()
    stale, errors = [], []

    def sub(m: re.Match) -> str:
        try:
            body = render(m["spec"])
        except (RecordError, json.JSONDecodeError, KeyError, IndexError) as e:
            errors.append(f"<!-- bench: {m['spec']} -->: {e}")
            return m[0]
        if body != m["body"]:
            stale.append(f"<!-- bench: {m['spec']} -->")
        return m[1] + body + m[4]

    return MARKER.sub(sub, text), stale, errors


def pages() -> list[Path]:
    """The pages whose markers are rendered: README.md and docs/*.md."""
    return [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 when a page is not its rendering")
    args = ap.parse_args(argv)
    bad = 0
    for page in pages():
        new, stale, errors = process(page)
        rel = page.relative_to(ROOT)
        for e in errors:
            print(f"{rel}: {e}", file=sys.stderr)
            bad = 1
        if args.check:
            for s in stale:
                print(f"{rel}: {s} is stale (python tools/bench_tables.py renders it)", file=sys.stderr)
                bad = 1
        elif stale:
            page.write_text(new)
            print(f"{rel}: {len(stale)} table(s) rendered")
    return bad


if __name__ == "__main__":
    sys.exit(main())
