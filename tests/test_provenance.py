"""Every result file records where it came from: the command as typed, the commit, the date, one
hardware line (cores and CPU model) and the wall time (agents.runs.provenance.result_meta)."""

from __future__ import annotations

import json
import os
import re
from datetime import datetime

from agents.cli.evaluate import main
from agents.runs import provenance as P


def test_hardware_line_names_cores_and_cpu():
    line = P.hardware_line()
    assert re.fullmatch(r"\d+-core \S.*", line), line
    assert line.startswith(f"{os.cpu_count()}-core ") and "\n" not in line


def test_command_line_is_what_a_user_types():
    assert P.command_line("evaluate.py", ["--axle", "both", "--json", "a b.json"]) == \
        "python evaluate.py --axle both --json 'a b.json'"
    assert P.command_line("torsioride-evaluate", ["--all"]) == "torsioride-evaluate --all"


def test_evaluate_json_carries_the_meta_block(tmp_path):
    out = tmp_path / "r.json"
    argv = ["--axle", "front", "--controller", "passive", "--episodes", "1", "--episode-s", "0.5", "--json", str(out)]
    assert main(argv, prog="evaluate.py") == 0
    meta = json.loads(out.read_text())["meta"]
    assert meta["command"] == "python evaluate.py " + " ".join(argv)
    assert meta["hardware"] == P.hardware_line() and meta["wall_s"] >= 0
    assert datetime.fromisoformat(meta["date"]).tzinfo is not None
    rev = P.git_revision()
    assert meta["commit"] == rev and (rev is None or re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", rev))
