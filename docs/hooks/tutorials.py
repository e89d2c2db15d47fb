"""mkdocs hook: every tutorial script ``docs/tutorials/NN_name.py`` becomes the page ``tutorials/NN_name.md``.

The scripts are in jupytext's percent format: a ``# %% [markdown]`` cell is Markdown written as comments, and a
``# %%`` cell is code. The page shows the Markdown, then the code in a fenced block. The figures are the PNG
files that the script itself writes into ``docs/tutorials/figures/`` when CI runs it (``.ci/run``), so the
page shows what the code made, not a picture drawn once by hand.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

CELL = re.compile(r"^# %%(?P<md> \[markdown\])?.*$", re.M)


def script_to_markdown(text: str, name: str) -> str:
    """Markdown for one percent-format script (text before the first cell marker, the module docstring and its
    imports of ``__future__``, is shown as code too when it holds code)."""
    out: list[str] = []
    marks = list(CELL.finditer(text))
    for k, m in enumerate(marks):
        body = text[m.end():marks[k + 1].start() if k + 1 < len(marks) else len(text)].strip("\n")
        if not body.strip():
            continue
        if m.group("md"):
            out.append("\n".join(ln[2:] if ln.startswith("# ") else ln.lstrip("#") for ln in body.splitlines()))
        else:
            out.append("```python\n" + body.rstrip() + "\n```")
    out.append(f"\n*This page is generated from `docs/tutorials/{name}`, which CI runs (`.ci/run`); run it yourself "
               f"with `python docs/tutorials/{name}`.*")
    return "\n\n".join(out) + "\n"


def on_files(files: Files, config: Any) -> Files:
    root = Path(config["docs_dir"]) / "tutorials"
    for script in sorted(root.glob("[0-9][0-9]_*.py")):
        uri = f"tutorials/{script.stem}.md"
        files.append(File.generated(config, uri, content=script_to_markdown(script.read_text(), script.name)))
    return files
