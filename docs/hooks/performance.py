"""mkdocs hook: the Performance page's tables come from the newest record in ``benchmarks/results/``.

``docs/performance.md`` holds the text; the marker ``<!-- benchmark-record -->`` is replaced by the record's
provenance (commit, date, load), its rows (min / median wall time, robot-steps/s, peak RSS) and its targets.
Nothing is copied by hand: a new record (``benchmarks/log_to_record.py``) changes the page on the next build.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

MARKER = "<!-- benchmark-record -->"
RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results"


def newest_record(results: Path = RESULTS) -> tuple[Path, dict[str, Any]]:
    """The record with the latest ``date`` (file names start with the date, so they sort the same way)."""
    files = sorted(results.glob("*.json"))
    if not files:
        raise FileNotFoundError(f"no benchmark record in {results}")
    recs = [(f, json.loads(f.read_text())) for f in files]
    return max(recs, key=lambda fr: (fr[1]["date"], fr[0].name))


def _rate(v: float | None) -> str:
    return "–" if v is None else f"{v / 1e6:.3f} M"


def _n(v: Any) -> str:
    return "–" if v is None else f"{v:,}"


def render(path: Path, rec: dict[str, Any]) -> str:
    """Markdown for one record."""
    load = lambda k: " / ".join(f"{x:.2f}" for x in rec[k]) if k in rec else "not recorded"  # noqa: E731
    lines = [
        f"**Record** `benchmarks/results/{path.name}`: {rec['benchmark']} in {rec['mode']} mode, "
        f"{rec.get('repeats', '?')} repeats per case (min and median).",
        "",
        f"- **Commit measured:** `{rec['commit'][:12]}` ({rec['commit_provenance']}).",
        f"- **Date:** {rec['date']} ({rec['date_provenance']}).",
        f"- **Machine:** python {rec.get('python', '?')}, {rec.get('cores', '?')} usable cores; load average "
        f"(1/5/15 min) before {load('load_before')}, after {load('load_after')}.",
        "",
        "| case | timed quantity | N | batch | steps | min (s) | median (s) | robot-steps/s (min) | peak RSS (MB) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for f in rec["figures"]:
        lines.append(f"| {f['case']} | {f['quantity']} | {_n(f['N'])} | {_n(f['batch'])} | {_n(f['steps'])} | "
                     f"{f['min_s']:.4g} | {f['median_s']:.4g} | {_rate(f['robot_steps_per_s_min'])} | "
                     f"{f.get('peak_rss_mb', '')} |")
    if rec.get("summary"):
        lines += ["", "What the bench printed under its table:", ""]
        lines += [f"- {s}" for s in rec["summary"]]
    if rec.get("targets"):
        lines += ["", "| target (engine issue) | measured (min / median) | verdict (on the median) |", "|---|---|---|"]
        lines += [f"| {t['target']} | {t['measured']} | {t['verdict']} |" for t in rec["targets"]]
    return "\n".join(lines)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    if MARKER not in markdown:
        return markdown
    path, rec = newest_record()
    return markdown.replace(MARKER, render(path, rec))
