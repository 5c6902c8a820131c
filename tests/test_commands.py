"""``gpd-viz tables``, ``plot`` and ``sweep`` on the committed bench records: what they print and draw, and
the one-line errors for what they cannot use."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest
from PIL import Image

from conftest import ROOT, SCENES
from gpd_viz import plots, sweep, tables
from gpd_viz.exit_codes import EXIT_OK, EXIT_USAGE

RECORDS = ROOT / "docs" / "bench"
HARD = RECORDS / "hard_cpu_2026-12-15.json"
WAYPOINT256 = RECORDS / "waypoint256_cpu_2026-12-17.json"


def command(module, argv: list[str]) -> argparse.Namespace:
    """``argv`` parsed as the command line parses it for ``module``'s command."""
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return parser.parse_args([str(a) for a in argv])


def some_records(path: Path, clock: str, keep: int = 40) -> Path:
    """A bench --json file of the first ``keep`` hard-set records, written as run on ``clock``."""
    data = json.loads(HARD.read_text())
    path.write_text(json.dumps({"options": {**data["options"], "clock": clock}, "records": data["records"][:keep]}))
    return path


def test_tables_print_both_tables_and_the_claims_with_a_renamed_planner(capsys):
    rename = ["--rename", WAYPOINT256, "waypoint=waypoint-256"]
    assert tables.run(command(tables, [HARD, WAYPOINT256, *rename])) == EXIT_OK
    out = capsys.readouterr().out
    assert "| planner | cubby_hard (n=200) |" in out  # Table I: success per problem set
    assert "| planner | denoise med (s) |" in out  # Table II: times, length, jerk
    assert "The paper's claims" in out
    # the renamed planner has rows of its own, and its own claims beside the waypoint planner's
    assert out.count("| waypoint-256 |") == 2 and "| gpd vs waypoint-256 (success) |" in out
    assert "| gpd vs waypoint (success) |" in out


@pytest.mark.parametrize(
    ("rename", "message"),
    [
        (["waypoint"], "--rename {file} waypoint: expected OLD=NEW, e.g. waypoint=waypoint-256"),
        (["nobody=x"], "{file}: no records of planner(s) nobody to rename"),
    ],
)
def test_tables_name_a_bad_rename(capsys, rename, message):
    args = command(tables, [WAYPOINT256, "--rename", WAYPOINT256, *rename])
    assert tables.run(args) == EXIT_USAGE
    assert capsys.readouterr().err == f"error: {message.format(file=WAYPOINT256)}\n"


def test_tables_and_plot_name_a_file_that_is_not_records(tmp_path, capsys):
    broken = tmp_path / "broken.json"
    broken.write_text('{"records": ')
    for module in (tables, plots):
        assert module.run(command(module, [HARD, broken])) == EXIT_USAGE
        err = capsys.readouterr().err
        assert err.startswith(f"error: {broken}: not JSON ("), err
    missing = tmp_path / "missing.json"
    assert tables.run(command(tables, [missing])) == EXIT_USAGE
    assert capsys.readouterr().err == f"error: [Errno 2] No such file or directory: '{missing}'\n"


def test_plot_draws_success_against_the_time_budget(tmp_path, capsys):
    out = tmp_path / "plots" / "anytime.png"
    assert plots.run(command(plots, [some_records(tmp_path / "cpu.json", "cpu", keep=400), "--out", out])) == EXIT_OK
    assert capsys.readouterr().out == f"wrote {out}\n"
    assert Image.open(out).size == (840, 540)  # 7 x 4.5 inches at 120 dpi


def test_plot_refuses_records_of_two_clocks_and_records_without_a_success(tmp_path, capsys):
    wall, cpu = some_records(tmp_path / "wall.json", "wall"), some_records(tmp_path / "cpu.json", "cpu")
    out = tmp_path / "anytime.png"
    assert plots.run(command(plots, [wall, cpu, "--out", out])) == EXIT_USAGE
    assert "different clocks" in capsys.readouterr().err
    data = json.loads(cpu.read_text())
    data["records"] = [r for r in data["records"] if not r["success"]]
    cpu.write_text(json.dumps(data))
    assert plots.run(command(plots, [cpu, "--out", out])) == EXIT_USAGE
    assert capsys.readouterr().err == "error: no successful record to plot\n"
    assert not out.exists()


def test_plot_names_the_file_it_writes_and_refuses_a_folder(tmp_path, capsys):
    records = some_records(tmp_path / "cpu.json", "cpu", keep=400)
    assert plots.run(command(plots, [records, "--out", tmp_path / "anytime"])) == EXIT_OK
    assert capsys.readouterr().out == f"wrote {tmp_path / 'anytime.png'}\n"  # the suffix matplotlib adds, said
    assert (tmp_path / "anytime.png").is_file()
    assert plots.run(command(plots, [records, "--out", tmp_path])) == EXIT_USAGE
    example = tmp_path / "plot.png"
    assert capsys.readouterr().err == f"error: --out {tmp_path}: a folder; give the file to write, e.g. {example}\n"


def test_sweep_plots_the_files_already_there(tmp_path, capsys):
    png = tmp_path / "steps.png"
    args = ["--param", "steps", "--problems", SCENES / "hard_sets", "--out", RECORDS / "sweep_steps_hard"]
    assert sweep.run(command(sweep, [*args, "--png", png, "--plot-only"])) == EXIT_OK
    assert capsys.readouterr().out == f"wrote {png}\n"
    assert Image.open(png).size == (720, 480)  # 6 x 4 inches at 120 dpi


def test_sweep_names_missing_records_and_bad_values(tmp_path, capsys):
    args = ["--param", "samples", "--problems", SCENES / "hard_sets", "--out", tmp_path, "--png", tmp_path / "x.png"]
    assert sweep.run(command(sweep, [*args, "--values", "8,16", "--plot-only"])) == EXIT_USAGE
    assert (
        capsys.readouterr().err
        == f"error: no records at {tmp_path / 'samples_8.json'}, {tmp_path / 'samples_16.json'}\n"
    )
    with pytest.raises(SystemExit):
        command(sweep, [*args, "--values", "8,0"])
    assert "'8,0': every value must be positive" in capsys.readouterr().err


def test_sweep_refuses_a_folder_for_the_plot_and_a_limit_bench_refuses(tmp_path, capfd):
    args = ["--param", "steps", "--values", "8", "--problems", SCENES / "cubby.json", "--out", tmp_path / "runs"]
    assert sweep.run(command(sweep, [*args, "--png", tmp_path])) == EXIT_USAGE
    example = tmp_path / "plot.png"
    assert capfd.readouterr().err == f"error: --png {tmp_path}: a folder; give the file to write, e.g. {example}\n"
    assert not (tmp_path / "runs").exists()  # refused before the first bench
    assert sweep.run(command(sweep, [*args, "--png", tmp_path / "x.png", "--limit", "0"])) == EXIT_USAGE
    assert "error: --limit must be positive" in capfd.readouterr().err  # bench's own refusal, as for bench --limit 0
    assert not (tmp_path / "runs" / "steps_8.json").exists()


@pytest.mark.slow
def test_sweep_runs_a_bench_per_value_and_resumes(tmp_path, capsys):
    """Two step counts on one problem: a bench --json file each, then the plot; run again, nothing new."""
    argv = ["--param", "steps", "--values", "2,4", "--planners", "gpd", "--problems", SCENES / "heldout" / "cubby"]
    argv += ["--limit", "1", "--out", tmp_path / "runs", "--png", tmp_path / "steps.png"]
    files = [tmp_path / "runs" / f"steps_{value}.json" for value in (2, 4)]
    assert sweep.run(command(sweep, argv)) == EXIT_OK
    for value, file in zip((2, 4), files):
        data = json.loads(file.read_text())
        assert data["options"]["steps"] == value and [r["planner"] for r in data["records"]] == ["gpd"]
    assert Image.open(tmp_path / "steps.png").size == (720, 480)
    written = [file.stat().st_mtime_ns for file in files]
    assert sweep.run(command(sweep, argv)) == EXIT_OK  # resumed: both files complete, no plan run again
    assert [file.stat().st_mtime_ns for file in files] == written
    assert capsys.readouterr().out.count("wrote") == 2
