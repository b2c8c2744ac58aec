"""A results page under ``docs/results/``: one Markdown page per table, written by the command it names.

The table commands (``geods reproduce``, ``geods lasa``, ``geods obstacles suite=all``, the robot
table) call :func:`write_results_page` when given ``docs_dir=<folder>``. The page replaces the
previous one of the same name (git keeps the history) and has a fixed header that says which
command wrote it, on which machine and when::

    <!-- written by: <command> -->
    # <Title> results

    Command: `<command>`
    Machine: <machine>
    Date: <YYYY-MM-DD>

followed by the tables, their notes and the figures (PNG copies in ``docs/results/<name>/``). The
text of the previous page from the line :data:`KEEP` on (the hand-written notes on where the
results differ from the paper, and why) is carried over to the end of the new page.
The run directory the page was written from stays the full record (LaTeX, CSV, PDFs, jobs).
"""

from __future__ import annotations

import datetime as _dt
import shutil
from pathlib import Path
from typing import Sequence

__all__ = ["HEADER", "KEEP", "command_line", "machine_line", "this_machine", "write_results_page"]

HEADER = "<!-- written by: {command} -->"
KEEP = "<!-- kept: the notes below survive a rewrite of this page by its command -->"
MAX_WIDTH = 1000  # px: figures are downscaled to this width on the page (docs/ stays small)


def machine_line(machine: dict) -> str:
    """One line from a :func:`geods_cli.tables.timing.describe_machine`-style dict (missing keys skipped)."""
    parts = [f"{machine[k]} cores" if k == "cores" and isinstance(machine[k], int) else str(machine[k])
             for k in ("cpu", "cores", "memory", "os") if machine.get(k)]
    if machine.get("torch"):
        parts.append(f"torch {machine['torch']}")
    return ", ".join(parts) if parts else "not recorded"


def command_line(fallback: str) -> str:
    """The ``geods …`` command this process was started as (for a page's header), or ``fallback``
    when it was not started by the ``geods`` entry point (a test, a Python caller)."""
    import shlex
    import sys

    if Path(sys.argv[0]).name != "geods":
        return fallback
    return "geods " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def this_machine() -> str:
    """The machine this process runs on, in one line (CPU model, cores, memory, OS, torch)."""
    import os
    import platform

    import torch

    from geods_cli.runs import cpu_info, memory_total

    return machine_line({"cpu": cpu_info().get("model name") or platform.processor() or platform.machine(),
                         "cores": f"{os.cpu_count()} cores", "memory": memory_total(),
                         "os": f"{platform.system()} {platform.release()}", "torch": torch.__version__})


def _copy_png(src: Path, dst: Path) -> None:
    """``src`` to ``dst``, downscaled to :data:`MAX_WIDTH` pixels wide if it is wider."""
    from PIL import Image

    with Image.open(src) as im:
        if im.width > MAX_WIDTH:
            im = im.resize((MAX_WIDTH, round(im.height * MAX_WIDTH / im.width)), Image.LANCZOS)
        im.save(dst, optimize=True)


def write_results_page(docs_dir: Path, name: str, title: str, command: str, machine: str,
                       sections: Sequence[tuple[str, str]], figures: Sequence[Path] = (),
                       run_dir: Path | None = None, date: _dt.date | None = None) -> Path:
    """Write ``docs_dir/<name>.md`` and copy the PNG ``figures`` into ``docs_dir/<name>/``.

    ``sections`` are ``(heading, markdown)`` pairs, in order (a table with its notes, a note on
    where the results differ from the paper, ...). Figures that do not exist are skipped; the
    figure folder is emptied first so that no figure of an older page survives. Returns the page.
    """
    docs_dir = Path(docs_dir)
    docs_dir.mkdir(parents=True, exist_ok=True)
    day = (date or _dt.date.today()).isoformat()
    lines = [HEADER.format(command=command), f"# {title} results", "", f"Command: `{command}`  ", f"Machine: {machine}  ",
             f"Date: {day}"]
    if run_dir is not None:
        lines[-1] += "  "
        lines.append(f"Run directory: `{run_dir}` (not versioned: the full record, LaTeX and CSV included)")
    for heading, body in sections:
        lines += ["", f"## {heading}", "", body.strip()]
    pngs = [Path(f) for f in figures if Path(f).suffix == ".png" and Path(f).is_file()]
    fig_dir = docs_dir / name
    if fig_dir.is_dir():
        shutil.rmtree(fig_dir)
    if pngs:
        fig_dir.mkdir()
        lines += ["", "## Figures", ""]
        for png in pngs:
            _copy_png(png, fig_dir / png.name)
            lines += [f"![{png.stem}]({name}/{png.name})", ""]
    page = docs_dir / f"{name}.md"
    old = page.read_text() if page.is_file() else ""
    if KEEP in old:
        lines += ["", old[old.index(KEEP):].rstrip("\n")]
    tmp = page.with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines).rstrip("\n") + "\n")
    tmp.replace(page)  # a page is never half written
    return page
