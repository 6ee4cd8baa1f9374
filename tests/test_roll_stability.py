"""The generated roll-stability table (agents/benchmark/roll_stability.py)."""

from agents.benchmark import roll_stability as RS
from torsioride_env import metrics


def test_markdown_has_every_setup_load_and_the_papers_statements():
    res = {a: {ld: {m: 0.1 * (1 + i + (ld == "loaded")) for i, m in enumerate(("A8",) + RS.COLUMNS)}
               for ld in RS.LOADS} for a in RS.SETUPS}
    head = {"command": "python -m agents.benchmark.roll_stability", "commit": "abc", "date": "d", "hardware": "h",
            "episodes": 16}
    md = RS.markdown(res, head)
    for a in RS.SETUPS:
        for ld in RS.LOADS:
            assert f"| {a} | {ld} |" in md
    assert all(f"`{m}`" in md for m in RS.COLUMNS) and all(m in metrics.BY_NAME for m in RS.COLUMNS)
    assert all(q in md for q in RS.PAPER) and "python -m agents.benchmark.roll_stability" in md
    # the change loaded against unloaded: roll.angle_rms_rad 0.2 -> 0.3, i.e. +50 %
    line = next(ln for ln in md.splitlines() if ln.startswith("| both | +"))
    assert line.split(" | ")[1] == "+50.0"


def test_the_shipped_table_is_the_generated_one():
    """docs/roll_stability.md is what its results file generates (numbers and header alike)."""
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    d = json.loads((root / "results" / "roll_stability.json").read_text())
    header = {k: d[k] for k in ("command", "commit", "date", "hardware", "episodes")}
    assert RS.markdown(d["results"], header) == (root / "docs" / "roll_stability.md").read_text()
    assert d["episodes"] >= 16 and set(d["results"]) == set(RS.SETUPS)
