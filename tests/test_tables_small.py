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
           "false_positives": 47795, "switches": 170330, "objects": 397415, "seconds": 15.2}
    text = tables.render([row], timed=True)
    assert "| argmax-only (best candidate per joint in each box) | 30.50 | −6.00 | 69.60 | 202,963 | 47,795 | 170,330 | 15 s |" in text
    assert "not reproducible" in text and "397,415 annotated joints" in text
