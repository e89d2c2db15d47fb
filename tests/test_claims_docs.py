"""The claims tables in README.md and docs/claims.md are the output of ``cftlab claims`` (issue 29, item 4).

docs/claims.json is what ``cftlab claims --samples 200 --workers 2 --json docs/claims.json`` wrote; ``cftlab
claims --from docs/claims.json --markdown [--compact]`` prints its tables again without running anything, and
this test checks that the README's and the docs' tables are exactly that output. (That the stored records are
what the samples give is checked on short runs in tests/test_claims_stats.py; the 200-sample run itself takes
most of an hour.)
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cftlab.cli import app

ROOT = Path(__file__).resolve().parents[1]
STORED = ROOT / "docs" / "claims.json"
BEGIN, END = "<!-- cftlab claims table: begin -->", "<!-- cftlab claims table: end -->"


def _block(path: Path) -> str:
    text = path.read_text()
    m = re.search(re.escape(BEGIN) + r"\n(.*?)\n" + re.escape(END), text, re.S)
    assert m, f"{path.name} has no claims table between {BEGIN!r} and {END!r}"
    return m.group(1).strip()


def _printed(*extra: str) -> str:
    r = CliRunner().invoke(app, ["claims", "--from", str(STORED), "--markdown", *extra])
    assert r.exit_code == 0, r.output
    return r.output.strip()


def test_the_stored_run_is_the_200_sample_one():
    res = json.loads(STORED.read_text())
    assert res["format"] == "cftlab-claims/1" and res["samples"] == 200
    assert {r["regime"] for r in res["records"]} == {"paper", "paper-learning"}
    need = {"claim", "regime", "criterion", "successes", "samples", "ci_low", "ci_high", "verdict", "baseline"}
    assert all(need <= set(r) and r["samples"] == 200 for r in res["records"])


@pytest.mark.parametrize("path,compact", [(ROOT / "README.md", True), (ROOT / "docs" / "claims.md", False)])
def test_table_is_the_commands_output(path, compact):
    assert _block(path) == _printed(*(["--compact"] if compact else [])), \
        f"{path.name}'s claims table is not `cftlab claims --from docs/claims.json --markdown" \
        f"{' --compact' if compact else ''}`"
