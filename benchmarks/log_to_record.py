"""Turn the text output of a full ``bench_engine.py`` run into one JSON record for ``benchmarks/results/``.

Usage::

    python benchmarks/bench_engine.py > run.txt          # full mode, about 7 minutes
    python benchmarks/log_to_record.py run.txt --commit $(git rev-parse HEAD) --date "$(date -u +%FT%TZ)" \
        > benchmarks/results/$(date -u +%F)-$(git rev-parse --short HEAD).json

The record keeps every row of the bench's table (case, timed quantity, N, batch, steps, min and median wall
time, robot-steps/s, peak RSS, CPU use of other processes), the load averages before and after, the targets
table and the summary lines, plus the text it was read from. Nothing is computed that the bench did not print.
The documentation's Performance page (``docs/hooks/performance.py``) is generated from the newest record.

Two formats are read: the current one (a ``case  timed quantity ... min s  median s`` table, bench_engine.py
since commit de2d2fc) and the first one (``case  N  B  steps  wall s ...``, one wall time per case).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from typing import Any

_NUM = r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?"


def _num(s: str) -> float | int | None:
    s = s.strip()
    if s in ("-", ""):
        return None
    v = float(s)
    return int(v) if re.fullmatch(r"\d+", s) else v


def _rate(s: str) -> float | None:
    s = s.strip()
    if s in ("-", ""):
        return None
    if s.endswith(" M"):
        return float(round(float(s[:-2]) * 1e6))
    return float(s)


def parse(text: str) -> dict[str, Any]:
    """The figures of one bench_engine.py output (either format)."""
    lines = text.splitlines()
    out: dict[str, Any] = {"figures": [], "targets": [], "summary": []}
    m = re.search(r"(\d+) repeat\(s\); python (\S+), (\d+) usable core", text)
    if m:
        out["repeats"], out["python"], out["cores"] = int(m.group(1)), m.group(2).rstrip(","), int(m.group(3))
    for tag, key in (("load average before", "load_before"), ("load average after", "load_after")):
        m = re.search(tag + r" \(1/5/15 min\): (" + _NUM + r") (" + _NUM + r") (" + _NUM + r")", text)
        if m:
            out[key] = [float(m.group(k)) for k in (1, 2, 3)]
    head = next((i for i, ln in enumerate(lines) if ln.startswith("case ") and "timed quantity" in ln), None)
    if head is not None:
        row = re.compile(r"^(?P<case>.{15})(?P<q>.*?)\s+(?P<N>\d+|-)\s+(?P<B>\d+|-)\s+(?P<steps>\d+|-)\s+"
                         r"(?P<min>" + _NUM + r")\s+(?P<med>" + _NUM + r")\s+(?P<rate>" + _NUM + r" M|-)"
                         r"(?:\s+(?P<peak>\d+))?(?:\s+(?P<other>" + _NUM + r"))?\s*$")
        case = None
        k = head + 2
        while k < len(lines) and (m := row.match(lines[k])):
            case = m["case"].strip() or case
            fig = {"case": case, "quantity": m["q"].strip(), "N": _num(m["N"]), "batch": _num(m["B"]),
                   "steps": _num(m["steps"]), "min_s": float(m["min"]), "median_s": float(m["med"]),
                   "robot_steps_per_s_min": _rate(m["rate"])}
            if m["peak"] is not None:
                fig["peak_rss_mb"] = int(m["peak"])
            if m["other"] is not None:
                fig["other_cores_cpu"] = float(m["other"])
            out["figures"].append(fig)
            k += 1
        after = lines[k:]
        tgt = next((i for i, ln in enumerate(after) if ln.startswith("target (issue)")), None)
        body = after[:tgt] if tgt is not None else after
        out["summary"] = [ln.strip() for ln in body if ln.strip() and not ln.startswith("load average")]
        if tgt is not None:
            hdr = after[tgt]
            c1, c2 = hdr.index("measured"), hdr.index("verdict")
            for ln in after[tgt + 2:]:
                if not ln.strip() or ln.startswith("load average"):
                    break
                out["targets"].append({"target": ln[:c1].strip(), "measured": ln[c1:c2].strip(),
                                       "verdict": ln[c2:].strip()})
        return out
    head = next((i for i, ln in enumerate(lines) if ln.startswith("case ") and "wall s" in ln), None)
    if head is None:
        raise SystemExit("log_to_record: no bench_engine table found")
    out["repeats"] = 1
    old = re.compile(r"^(\S+)\s+(\d+)\s+(\d+)\s+(\d+)\s+(" + _NUM + r")\s+(" + _NUM + r")\s+(" + _NUM + r")\s+(\d+)")
    k = head + 2
    while k < len(lines) and (m := old.match(lines[k])):
        out["figures"].append({"case": m[1], "quantity": m[1], "N": int(m[2]), "batch": int(m[3]),
                               "steps": int(m[4]), "min_s": float(m[5]), "median_s": float(m[5]),
                               "robot_steps_per_s_min": float(m[7]), "peak_rss_mb": int(m[8]),
                               "note": "one run per case: min and median are that run's wall time"})
        k += 1
    out["summary"] = [ln.strip() for ln in lines[k:] if ln.strip()]
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", help="bench_engine.py output (text)")
    ap.add_argument("--commit", required=True, help="the commit whose code was measured")
    ap.add_argument("--commit-provenance", default="given by the person who ran the bench")
    ap.add_argument("--date", required=True, help="when the run was made (ISO 8601)")
    ap.add_argument("--date-provenance", default="the time of the run")
    ap.add_argument("--note", action="append", default=[])
    args = ap.parse_args(argv)
    text = open(args.log).read()
    rec = {"benchmark": "benchmarks/bench_engine.py", "mode": "full", "commit": args.commit,
           "commit_provenance": args.commit_provenance, "date": args.date, "date_provenance": args.date_provenance,
           **parse(text), "notes": args.note, "source_text": text}
    json.dump(rec, sys.stdout, indent=1, ensure_ascii=False)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
