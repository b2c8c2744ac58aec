"""The results page: fixed header, sections in order, figures copied, an old page replaced whole."""

from pathlib import Path

from geods_cli.results_page import machine_line, write_results_page


def _png(path: Path, width: int = 40) -> Path:
    from PIL import Image

    Image.new("RGB", (width, 20), "white").save(path)
    return path


def test_page_has_header_sections_and_figures(tmp_path):
    fig = _png(tmp_path / "bars.png")
    (tmp_path / "bars.pdf").write_bytes(b"%PDF")
    page = write_results_page(tmp_path / "docs", "evaluation", "Evaluation", "make reproduce-tables", "cpu X, 2",
                              [("Table", "| a |\n|---|\n| 1 |"), ("Notes", "differs because y")],
                              figures=[fig, tmp_path / "bars.pdf", tmp_path / "missing.png"])
    text = page.read_text()
    lines = text.splitlines()
    assert lines[0] == "<!-- written by: make reproduce-tables -->"
    assert lines[1] == "# Evaluation results"
    assert "Machine: cpu X, 2" in text and "Date: " in text
    assert text.index("## Table") < text.index("## Notes") < text.index("## Figures")
    assert (tmp_path / "docs" / "evaluation" / "bars.png").is_file()
    assert not (tmp_path / "docs" / "evaluation" / "bars.pdf").exists()  # PNG only: docs stay small
    assert "![bars](evaluation/bars.png)" in text


def test_rewrite_drops_old_figures(tmp_path):
    docs = tmp_path / "docs"
    write_results_page(docs, "lasa", "LASA", "make benchmark-lasa", "m", [], figures=[_png(tmp_path / "old.png")])
    write_results_page(docs, "lasa", "LASA", "make benchmark-lasa", "m", [("T", "x")], figures=[_png(tmp_path / "new.png")])
    assert sorted(p.name for p in (docs / "lasa").iterdir()) == ["new.png"]
    assert "old.png" not in (docs / "lasa.md").read_text()
    assert not list(docs.glob("*.tmp"))


def test_wide_figures_are_downscaled(tmp_path):
    from PIL import Image

    from geods_cli.results_page import MAX_WIDTH

    write_results_page(tmp_path / "docs", "ablation", "Ablation", "c", "m", [], figures=[_png(tmp_path / "w.png", 3000)])
    with Image.open(tmp_path / "docs" / "ablation" / "w.png") as im:
        assert im.width == MAX_WIDTH and im.height == round(20 * MAX_WIDTH / 3000)


def test_machine_line_skips_missing_keys():
    assert machine_line({"cpu": "AMD", "cores": 2, "torch": "2.13.0"}) == "AMD, 2 cores, torch 2.13.0"
    assert machine_line({}) == "not recorded"


def test_notes_after_the_keep_line_survive_a_rewrite(tmp_path):
    from geods_cli.results_page import KEEP

    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "robot.md").write_text(f"old header\n\n## Table\n\nold numbers\n\n{KEEP}\n\n## Where it differs\n\nbecause.\n")
    text = write_results_page(docs, "robot", "Robot", "c", "m", [("Table", "new numbers")]).read_text()
    assert "old numbers" not in text and "new numbers" in text
    assert text.rstrip().endswith(f"{KEEP}\n\n## Where it differs\n\nbecause.")
    assert text.count(KEEP) == 1
    text2 = write_results_page(docs, "robot", "Robot", "c", "m", [("Table", "newer")]).read_text()
    assert text2.count(KEEP) == 1 and "because." in text2
