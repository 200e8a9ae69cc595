"""``gaitsim bench --quick`` produces every figure as a ratio measured in one run (slow)."""

import pytest


@pytest.mark.slow
def test_bench_quick_reports_every_ratio():
    from gaitsim.app import bench

    report = bench.run(quick=True, repeats=1)
    assert report["replay"]["ratio_replay_over_raw"] > 0
    assert report["robustness"]["ratio"] > 0
    assert report["sweep_executor"]["speedup"] > 0
    assert report["outputs"]["render_fps"] > 0
    assert report["cyclic"]["one_optimum_feasible"] and report["cyclic"]["one_optimum_V1_s"] > 0
    text = bench.format_table(report)
    assert "replay / raw mj_step" in text and "sweep speed-up" in text
    assert "kaddar9 optimum" in text


def test_bench_only_names_its_sections(capsys):
    from gaitsim.app import bench_replay, cli

    assert bench_replay.parse_only("replay, batch,validate") == ["replay", "batch", "validate"]
    assert cli.main(["bench", "--only", "replay,render", "--json"]) == 2
    err = capsys.readouterr().err
    assert "--only must name sections of ['replay', 'batch', 'wbc', 'validate']" in err
    assert err.count("\n") == 1
