"""The golden-output comparison masks wall-clock times, pids, paths and caches, never a computed
number: ``benchmarks/golden_outputs.py``'s :func:`mask` and :data:`SKIPPED` on report, JSON and
progress text as swashlab writes them."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "golden_outputs", ROOT / "benchmarks" / "golden_outputs.py"
)
golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(golden)


def test_timing_columns_and_rows_are_masked_physics_columns_are_not():
    text = (
        "| method | trials complete | feasible | failed | time [s] | storage |\n"
        "|---|---|---|---|---|---|\n"
        "| optuna-nsga2 | 320 | 43 | 0 | 36.0 | x |\n"
        "\n"
        "| design | x_R rise [s] | x_R settling [s] |\n"
        "|---|---|---|\n"
        "| best | 0.04717 | 1.819 |\n"
        "| run time [s] | 65.6 | 65.7 |\n"
        "<thead><tr><th>start</th><th>time [s]</th><th>bandwidth [Hz]</th></tr></thead>\n"
        "<tbody>\n"
        '<tr><td class="num">1</td><td class="num">13.61</td><td class="num">1.373</td></tr>\n'
        "</tbody></table></div>\n"
        '<tr><td>x_R rise [s]</td><td class="num">0.04717</td></tr>\n'
    )
    masked = golden.mask(text)
    assert "| optuna-nsga2 | 320 | 43 | 0 | <dur> | x |" in masked
    assert "| best | 0.04717 | 1.819 |" in masked  # rise and settling times are results
    assert "| run time [s] | <dur> | <dur> |" in masked
    assert '<td class="num"><dur></td><td class="num">1.373</td>' in masked
    assert '<td>x_R rise [s]</td><td class="num">0.04717</td>' in masked


def test_json_timings_heartbeats_and_tracebacks_are_masked_results_are_not():
    text = (
        '"us_per_sample": 1160.97,\n"metrics_split_seconds": {"eig": 10.7, "usage": 0.2},\n'
        '"settling_time_s": 1.819,\n"bandwidth_hz": 5.1417,\n'
        "[    4.8 s] ipopt 0/1 starts, start 1 of 1, iteration 21, bandwidth 1.73 Hz\n"
        "[   11.8 s] ipopt start 1 of 1: Solve_Succeeded, 6 iterations, 0.6 s, bandwidth 4.067 Hz\n"
        '  File "/tmp/head9pp/swashlab/design/loop/design.py", line 31, in __post_init__\n'
        "peak supply flow 0.95 L/min; 30 s simulated in 1401 ms\n"
    )
    masked = golden.mask(text)
    assert '"us_per_sample": <µs>' in masked
    assert '"metrics_split_seconds": <dur>' in masked
    assert '"settling_time_s": 1.819' in masked and '"bandwidth_hz": 5.1417' in masked
    assert "iteration 21" not in masked  # a heartbeat: which iterations print is the clock's
    assert (
        "[<dur>] ipopt start 1 of 1: Solve_Succeeded, 6 iterations, <dur>, bandwidth 4.067 Hz"
        in (masked)
    )
    assert 'File "<path>", line <n>, in __post_init__' in masked
    assert "0.95 L/min; 30 s simulated in <dur>" in masked


def test_compare_skips_caches_and_leases_and_finds_a_changed_number(tmp_path):
    for side, (bandwidth, pid, seconds) in {
        "a": ("5.1417", 101, 3.2),
        "b": ("5.1417", 202, 9.9),
    }.items():
        (tmp_path / side / ".cache").mkdir(parents=True)
        (tmp_path / side / ".cache" / "fontlist.json").write_text(str(pid))
        (tmp_path / side / "x.lease").write_text(f"vm {pid}")
        (tmp_path / side / "00.out").write_text(
            f'{{"bandwidth_hz": {bandwidth}, "seconds": {seconds}}}'
        )
    assert golden.compare(tmp_path / "a", tmp_path / "b") == 0
    (tmp_path / "b" / "00.out").write_text('{"bandwidth_hz": 5.1418, "seconds": 1.0}')
    assert golden.compare(tmp_path / "a", tmp_path / "b") == 1
