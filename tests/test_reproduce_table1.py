"""examples/reproduce_table1.py: methods without a result show as "not yet run", never as a number."""

import json

import pytest
from example_helpers import load_example


@pytest.fixture(scope="module")
def table1():
    return load_example("reproduce_table1")


def _result(success: float, mse: float, task: str = "velocity") -> dict:
    entry = {"success_rate": success, "tracking_mse": mse, "episodes": 100}
    return {
        "task": task,
        "episodes": 100,
        "per_gait": {g: dict(entry) for g in ("trot", "bound", "pace", "pronk")},
        "total": entry,
    }


def test_missing_methods_are_marked_and_found_ones_sit_beside_the_paper(table1, tmp_path):
    (tmp_path / "table1").mkdir()
    (tmp_path / "table1" / "bet.json").write_text(json.dumps(_result(0.9, 0.25)))
    (tmp_path / "dmloco_finetuned_seed1.json").write_text(json.dumps(_result(0.995, 0.031)))  # a cited file
    text = table1.markdown(table1.assemble(tmp_path))
    rows = {tuple(c.strip() for c in line.split("|")[1:3]): line for line in text.splitlines() if line.startswith("| ")}
    total = [c.strip() for c in rows[("**total**", "success %")].split("|")[1:-1]]
    header = [c.strip() for c in text.splitlines()[0].split("|")[1:-1]]
    cell = dict(zip(header, total))
    assert cell["BeT ours"] == "90" and cell["BeT paper"] == "89.75"
    assert cell["DiffuseLoco ours"] == "not yet run" and cell["DiffuseLoco paper"] == "98.75"
    assert cell["WTW ours"] == "not yet run" and cell["Cassi ours"] == "not yet run"
    assert cell["DMLoco ours"] == "99.5" and cell["DMLoco paper"] == "100"
    for row, line in rows.items():
        if row[0] in ("gait", "---"):
            continue
        assert "nan" not in line.lower()


def test_the_heat_table_is_written_with_missing_methods(table1, tmp_path):
    path = table1.heat_table(table1.assemble(tmp_path), tmp_path / "table1.png")
    assert path.stat().st_size > 10_000


def test_a_result_of_another_protocol_is_refused(table1, tmp_path):
    (tmp_path / "table1").mkdir()
    (tmp_path / "table1" / "bet.json").write_text(json.dumps(_result(0.9, 0.25, task="transition")))
    with pytest.raises(ValueError, match="is a 'transition' result; BeT is evaluated on 'velocity'"):
        table1.assemble(tmp_path)


def test_run_refuses_a_method_without_an_implementation(table1, tmp_path):
    with pytest.raises(SystemExit, match="X has no implementation"):
        table1.run_method(table1.Method("x", "X", ""), tmp_path, None, [0], 1)
