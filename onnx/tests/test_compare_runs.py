"""onnx/scripts/compare_runs.py: the validation curves of runs at the steps they share."""
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "onnx" / "scripts"))


def _run(tmp_path, name, steps, offroad):
    d = tmp_path / name
    d.mkdir()
    val = [{"step": s, "elbo": 10.0 + s, "nll_pos": 1.0, "nll_speed": 2.0, "prior_ade": 3.0, "prior_offroad": o,
            "prior_collision": 0.0} for s, o in zip(steps, offroad)]
    (d / "history.json").write_text(json.dumps({"val": val}))
    return d


def test_rows_are_the_steps_every_run_reached(tmp_path, capsys):
    from compare_runs import main
    a = _run(tmp_path, "a", [0, 500, 1000], [0.3, 0.2, 0.1])
    b = _run(tmp_path, "b", [0, 500], [0.3, 0.25])
    main([str(a), str(b), "--metric", "prior_offroad"])
    rows = [l for l in capsys.readouterr().out.splitlines() if l.startswith("| ") and l[2].isdigit()]
    assert rows == ["| 0 | 0.300 | 0.300 |", "| 500 | 0.200 | 0.250 |"]
