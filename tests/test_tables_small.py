"""The committed baseline tables are what the code produces (CI regenerates the `small` one),
and the marker replacement that writes them refuses ambiguous or missing markers."""

import pytest

from baselines import tables


def test_committed_small_table_is_what_the_code_produces(capsys):
    status = tables.main(["--check"])
    out = capsys.readouterr().out
    assert status == 0, out


def test_replace_table_rewrites_only_between_the_markers():
    text = "before\n<!-- baselines-table:small begin -->\nold\n<!-- baselines-table:small end -->\nafter\n"
    new = tables.replace_table(text, "small", "| new |\n", "X.md")
    assert new == "before\n<!-- baselines-table:small begin -->\n| new |\n<!-- baselines-table:small end -->\nafter\n"
    assert tables.replace_table(new, "small", "| new |\n", "X.md") == new


@pytest.mark.parametrize("text", ["no markers\n", ("<!-- baselines-table:val begin -->\n<!-- baselines-table:val end -->\n" * 2)])
def test_replace_table_needs_exactly_one_marker_pair(text):
    with pytest.raises(ValueError, match=r"X\.md: found [02] .*baselines-table:val"):
        tables.replace_table(text, "val", "t\n", "X.md")


def test_every_target_file_has_its_markers():
    for name, files in tables.TARGETS.items():
        for rel in files:
            assert tables.committed_table(name, tables.ROOT / rel).strip(), f"{rel}: empty {name} table"


def test_render_marks_run_time_as_machine_dependent():
    row = {"name": "argmax", "map": 30.5, "mota": -6.0, "precision": 69.6, "misses": 202963,
           "false_positives": 47795, "switches": 170330, "objects": 397415, "seconds": 15.2, "load": 2.5}
    text = tables.render([row], timed=True)
    assert "| argmax-only (best candidate per joint in each box) | 30.50 | −6.00 | 69.60 | 202,963 | 47,795 | 170,330 | 15 s |" in text
    assert "not reproducible" in text and "397,415 annotated joints" in text
    assert "load average 2.5–2.5" in text


def test_findings_are_computed_from_the_rows():
    def row(name, map_, mota, fp, ids, misses):
        return {"name": name, "map": map_, "mota": mota, "precision": 0.0, "misses": misses,
                "false_positives": fp, "switches": ids, "objects": 10, "seconds": None, "load": None}

    rows = [row("argmax", 30.0, 1.0, 100, 50, 10), row("ljpa", 31.5, 2.0, 80, 40, 12),
            row("bbox-ljpa", 35.0, 30.0, 60, 20, 5), row("stgraph", 36.0, 34.25, 30, 5, 9)]
    assert tables.findings(rows) == [
        "- L-JPA − argmax-only: mAP +1.50, 20 % fewer false positives.",
        "- Spatio-temporal graph − box tracking: MOTA +4.25, mAP +1.00, false positives ×0.50, "
        "ID switches ×0.25, misses +4.",
        "",
    ]


def test_reused_benchmark_must_be_the_tables_size_and_seed(tmp_path):
    (tmp_path / "benchmark.json").write_text('{"size": "tiny", "seed": 0, "generator_version": "1"}')
    with pytest.raises(ValueError, match=r"benchmark\.json: found .*'tiny'.*expected .*'small'"):
        tables.measure("small", timed=False, benchmark=tmp_path)
