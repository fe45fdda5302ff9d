"""`flipbench report`: timing statistics, the Pareto front, the document writer and a tiny report end to end.

The end-to-end tests run the NumPy solver on tiny variants of the real cases
(--set overrides), so they take seconds; the full `--quick` report is the
slow tier (tox -e report runs it too).
"""

from __future__ import annotations

import base64
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from flipbench import render, timing
from flipbench.report import pareto, stages, threshold
from flipbench.report.build import build_report
from flipbench.report.convergence import ConvergenceSpec
from flipbench.report.document import Report
from flipbench.report.profiles import Profile, RenderSpec
from flipbench.report.stages import StageSpec
from flipbench.report.threshold import ThresholdSpec
from flipbench.solver_api import make_solver
from flipbench.sweep import load_sweep, run_points

ROOT = Path(__file__).resolve().parents[1]
BLOB, DAM, TG = (str(ROOT / "cases" / n) for n in ("dense_blob", "dam_break_2d", "taylor_green_box"))
#: dense_blob on 5^3 cells (~1,000 particles) and dam_break_2d on 40x40x1 (~1,600): seconds, not minutes.
TINY_BLOB = ("domain.refine=0.2", "time.end=0.02", "time.output_every=0.01")
TINY_DAM = ("domain.refine=0.25", "time.end=0.02")
#: dam_break_2d in a slab 4 h thick on 10 x 10 x 1 cells: refine 1, 2, 4 for the convergence section.
TINY_SLAB = ("domain.cells=[10,10,1]", "domain.size=[0.584,0.584,0.0584]", "time.end=0.02",
             "output.particles=false", "output.grid=false")


# --------------------------------------------------------------------------- statistics


def test_median_interval_reaches_95_percent_from_six_samples():
    interval = timing.median_interval([5.0, 1.0, 4.0, 2.0, 6.0, 3.0])
    assert interval.median == 3.5
    assert (interval.low, interval.high) == (1.0, 6.0)
    assert interval.coverage == pytest.approx(1 - 2 / 64)


def test_median_interval_narrows_with_more_samples_and_keeps_coverage():
    rng = np.random.default_rng(3)
    samples = rng.lognormal(size=200)
    interval = timing.median_interval(samples)
    assert interval.coverage >= 0.95
    assert interval.low < np.median(samples) < interval.high
    # Distribution-free: the ranks are those of the binomial(200, 1/2) 95 % interval (86th and 115th).
    ordered = np.sort(samples)
    assert interval.low == ordered[85] and interval.high == ordered[114]


def test_median_interval_of_few_samples_reports_its_lower_coverage():
    interval = timing.median_interval([2.0, 1.0, 3.0])
    assert (interval.low, interval.high) == (1.0, 3.0)
    assert interval.coverage == pytest.approx(0.75)


def test_ratio_interval_covers_the_true_ratio_in_most_experiments():
    rng = np.random.default_rng(1)
    hits, widths = 0, []
    for _ in range(200):
        slow = 10.0 * (1 + 0.02 * rng.standard_normal(12))
        fast = 8.0 * (1 + 0.02 * rng.standard_normal(12))
        ratio = timing.ratio_interval(fast, slow)
        hits += ratio.low <= 0.8 <= ratio.high
        widths.append(ratio.high - ratio.low)
    # Percentile bootstrap of medians from 12 samples undercovers a little; 95 % nominal.
    assert hits / 200 >= 0.88 and np.median(widths) < 0.05


def test_paired_ratios_cancel_drift_that_the_pairs_share():
    rng = np.random.default_rng(5)
    load = rng.uniform(1.0, 3.0, size=8)  # the machine's slowdown, shared by both runs of a repeat
    always = 10.0 * load * (1 + 0.01 * rng.standard_normal(8))
    adaptive = 8.0 * load * (1 + 0.01 * rng.standard_normal(8))
    paired = timing.paired_ratio_interval(adaptive, always)
    unpaired = timing.ratio_interval(adaptive, always)
    # Ratio noise ~1.4 %: the full range of 8 ratios spans about +-2.5 %; the load spans 3x.
    assert paired.low <= 0.8 <= paired.high and paired.high - paired.low < 0.05
    assert unpaired.high - unpaired.low > 5 * (paired.high - paired.low)
    assert paired.coverage == pytest.approx(1 - 2 / 256)  # 95 % needs the full range of 8 (j = 2 gives 93 %)


def test_speedup_is_one_minus_the_time_ratio_with_swapped_bounds():
    ratio = timing.ratio_interval([8.0, 8.1, 7.9, 8.0], [10.0, 10.1, 9.9, 10.0])
    saved = timing.speedup(ratio)
    assert saved.median == pytest.approx(0.2)
    assert saved.low == pytest.approx(1 - ratio.high) and saved.high == pytest.approx(1 - ratio.low)


def test_interleaved_order_puts_every_variant_in_every_position():
    variants = ["off", "always", "adaptive", "local"]
    orders = [timing.interleaved_order(variants, r) for r in range(4)]
    for position in range(4):
        assert sorted(o[position] for o in orders) == sorted(variants)


# --------------------------------------------------------------------------- Pareto


def test_pareto_front_keeps_exactly_the_undominated_points():
    cost = np.array([1.0, 2.0, 3.0, 2.5, 4.0, np.nan])
    error = np.array([0.5, 0.3, 0.1, 0.4, 0.1, 0.0])
    assert pareto_mask_list(cost, error) == [True, True, True, False, False, False]


def pareto_mask_list(cost, error):
    return pareto.pareto_mask(cost, error).tolist()


def _record(labels, cost, error, overrides=None):
    overrides = [f"{a}={v}" for a, v in labels] if overrides is None else overrides
    return {"point": {"study": "s", "solver": "cpp", "labels": labels, "overrides": overrides},
            "result": {"wall_s_per_sim_s": cost, "err_taylor_green_energy": error,
                       "ms_per_step_median": cost, "volume_drift_abs_max": 0.0}}


def test_no_conclusion_from_points_whose_settings_do_not_show_the_axis_value():
    """The old accuracy_vs_cost.yaml: the mode axis's points ended with density_correction.mode=off."""
    mode = "density_correction.mode"
    records = [_record([[mode, "off"]], 10.0, 0.02),
               _record([[mode, "always"]], 8.0, 0.02, [f"{mode}=always", f"{mode}=off"]),
               _record([[mode, "adaptive"]], 9.0, 0.02)]
    records[2]["result"]["settings"] = {mode: "off"}  # what the run recorded
    excluded = []
    (study,) = pareto.studies_from_records(records, excluded)
    assert list(study.frame[mode]) == ["off"]
    reasons = [reason for _, reason in excluded]
    assert reasons == [f"{mode} is tested as always but the point's last setting is {mode}=off",
                       f"{mode} is tested as adaptive but the run recorded 'off'"]
    assert "instead of" not in pareto.paragraph(study)


def test_paragraph_reads_the_numbers_against_the_baseline():
    records = [_record([["transfer.scheme", "flip"]], 10.0, 0.02),
               _record([["transfer.scheme", "apic"]], 12.0, 0.01),
               _record([["transfer.scheme", "pic"]], 9.0, 0.2)]
    (study,) = pareto.studies_from_records(records)
    text = pareto.paragraph(study)
    assert "transfer.scheme=apic instead of flip costs 20 % more" in text
    assert "cuts the error from 0.02 to 0.01" in text
    assert "transfer.scheme=pic instead of flip costs 10 % less" in text
    assert "3 of 3 points are on the front" in text


# --------------------------------------------------------------------------- document


def test_document_writes_a_csv_per_table_and_embeds_its_images(tmp_path):
    import matplotlib.pyplot as plt

    report = Report(tmp_path, "t")
    report.table("numbers", "Numbers", [{"a": 1, "b": float("nan")}, {"a": 2, "b": 0.5}])
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    report.figure(fig, "line", "a line")
    report.write()
    assert pd.read_csv(tmp_path / "numbers.csv")["a"].tolist() == [1, 2]
    page = (tmp_path / "index.html").read_text()
    (data,) = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert base64.b64decode(data) == (tmp_path / "line.png").read_bytes()
    markdown = (tmp_path / "report.md").read_text()
    assert "| 1 | – |" in markdown and "(numbers.csv)" in markdown and "![a line](line.png)" in markdown


# --------------------------------------------------------------------------- sections on the NumPy solver


class RecordingFactory:
    """make_solver, remembering the density-correction mode of each solver built, in order."""

    def __init__(self):
        self.built = []

    def __call__(self, name, case, particles, threads=None):
        dc = case.density_correction
        self.built.append(dc.mode if dc.scope == "global" or dc.mode == "off" else f"{dc.mode} local")
        return make_solver(name, case, particles, threads=threads)


def test_threshold_modes_are_interleaved_and_trigger_as_their_mode_says():
    factory = RecordingFactory()
    result = threshold.run_threshold(ThresholdSpec(BLOB, "python", TINY_BLOB, repeats=2), factory)
    modes = list(threshold.MODES)
    assert factory.built == modes + modes[1:] + modes[:1]  # rotated by one in the second repeat
    rows = {r["mode"]: r for r in threshold.cost_rows(result)}
    assert rows["off"]["dc_share"] == 0.0 and rows["always"]["dc_share"] == 1.0
    assert rows["adaptive"]["dc_share"] > 0  # the blob starts 4.4x over rest density
    assert math.isnan(rows["off"]["speedup_pct"]) and rows["adaptive"]["runs"] == 2
    accuracy = {r["mode"]: r for r in threshold.accuracy_rows(result)}
    assert accuracy["always"]["rho_max"] < accuracy["off"]["rho_max"]  # the correction pushes cells apart


def test_stage_absent_exactly_when_its_effect_is_not_listed():
    results = [stages.run_stages(StageSpec(case, "python", overrides, steps=3, warmup=1))
               for case, overrides in ((DAM, TINY_DAM), (TG, ("time.end=0.1",)))]
    dam, tg = results
    assert "density_correction" not in dam.medians_ms and "forces" in dam.medians_ms
    assert "forces" not in tg.medians_ms and "viscosity" in tg.medians_ms
    assert all(r.absent_matches_effects for r in results)


def test_sweep_points_on_a_local_dask_cluster_match_the_local_run(tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] (the dist extra) is needed")
    sweep = _tiny_sweep(tmp_path)
    points = sweep.points[:2]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = run_points(points, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    local = run_points(points, tmp_path / "local", workers=1, progress=False)
    for a, b in zip(remote.records, local.records):
        assert a["key"] == b["key"]
        assert a["result"]["err_martin_moyce_1952_front"] == b["result"]["err_martin_moyce_1952_front"]
        assert a["result"]["steps"] == b["result"]["steps"] > 0


def _tiny_sweep(tmp_path: Path):
    path = tmp_path / "tiny.yaml"
    path.write_text(f"""sweep: 1
name: tiny
studies:
  - name: dam_break_2d
    case: {DAM}
    solvers: [python]
    set: [domain.refine=0.25, time.end=0.06]
    design: star
    axes:
      transfer.scheme: [flip, pic, apic]
""")
    return load_sweep(path)


def _tiny_profile(tmp_path: Path) -> Profile:
    _tiny_sweep(tmp_path)
    return Profile(
        name="test",
        threshold=(ThresholdSpec(BLOB, "python", TINY_BLOB, "5^3 cells", repeats=2),
                   ThresholdSpec(DAM, "python", TINY_DAM, "40x40x1 cells", repeats=2)),
        stages=(StageSpec(BLOB, "python", TINY_BLOB, steps=2, warmup=0),
                StageSpec(DAM, "python", TINY_DAM, steps=2, warmup=0)),
        sweep_file=tmp_path / "tiny.yaml",
        renders=(RenderSpec(DAM, "python", TINY_DAM, (0.0, 0.02)),),
        convergence=(ConvergenceSpec(DAM, "python", (1.0, 2.0, 4.0), TINY_SLAB),),
    )


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    (tmp / "out").mkdir()
    (tmp / "out" / "error-2.txt").write_text("a traceback from an earlier build of this folder\n")
    code = build_report(tmp / "out", _tiny_profile(tmp), log=lambda _: None)
    return code, tmp / "out"


def test_tiny_report_writes_markdown_html_and_a_csv_for_every_table(tiny_report):
    code, out = tiny_report
    assert code == 0, (out / "error-1.txt").read_text() if (out / "error-1.txt").exists() else ""
    markdown = (out / "report.md").read_text()
    tables = re.findall(r"\(\[([\w\-]+)\.csv\]\(\1\.csv\)\)", markdown)
    assert {"threshold", "threshold_accuracy", "threshold_speedup", "stages", "accuracy_points",
            "machine", "cases_used", "libraries", "convergence_dam_break_2d_python"} <= set(tables)
    for name in tables:
        assert len(pd.read_csv(out / f"{name}.csv")) > 0, name
    for image in re.findall(r"!\[[^\]]*\]\(([\w\-]+\.png)\)", markdown):
        assert (out / image).stat().st_size > 1000, image
    page = (out / "index.html").read_text()
    assert "<img src=\"data:image/png;base64," in page and 'src="http' not in page
    assert not list(out.glob("error-*.txt")), "an earlier build's error file outlived a build that did not fail"
    packed = re.search(r"seeded at ([\d.]+) times rest density \(its case file\); at t = 0 its liquid measures "
                       r"([\d.]+) of its rest volume", markdown)
    assert packed, "the packed blob's note gives the volume measured at t = 0"
    assert 0.8 / float(packed[1]) < float(packed[2]) < 1.0  # what the run measured, near 1/packing


class _Collecting:
    """The report surface convergence_section writes to, recording the table names."""

    def __init__(self):
        self.tables = []

    def paragraph(self, text):
        pass

    def table(self, name, title, frame):
        self.tables.append((name, len(frame)))

    def image(self, data, name, caption):
        pass


def test_convergence_section_replaces_a_stale_run_in_its_own_folder_and_reuses_a_current_one(tmp_path):
    from flipbench.report.convergence import convergence_section
    logs = []
    stale = ConvergenceSpec(DAM, "python", (1.0, 2.0, 4.0), TINY_SLAB + ("time.end=0.01",))
    convergence_section(_Collecting(), stale, tmp_path, logs.append)
    current = ConvergenceSpec(DAM, "python", (1.0, 2.0, 4.0), TINY_SLAB)
    report = _Collecting()
    convergence_section(report, current, tmp_path, logs.append)  # another resolved case: replaced
    assert report.tables and report.tables[0][1] > 0
    assert not any("reusing" in line for line in logs)
    logs.clear()
    convergence_section(_Collecting(), current, tmp_path, logs.append)
    assert sum("reusing" in line for line in logs) == 3


def test_tiny_report_records_commit_machine_and_case_hashes(tiny_report):
    _, out = tiny_report
    machine = pd.read_csv(out / "machine.csv").set_index("item")["value"]
    assert re.fullmatch(r"[0-9a-f]{40}", machine["git commit"])
    assert machine["CPU"] and "threads used" in machine
    cases = pd.read_csv(out / "cases_used.csv")
    assert cases["files"].str.contains("case.yaml sha256:").all() and (cases["seed"] == 1).all()


def test_tiny_report_renders_or_says_why_not(tiny_report):
    _, out = tiny_report
    markdown = (out / "report.md").read_text()
    if render.unavailable_reason() is None:
        assert len(list(out.glob("render_dam_break_2d_*.png"))) == 2
    else:
        assert "Renders skipped:" in markdown


def test_report_notes_skipped_renders_when_rendering_is_unavailable(tmp_path, monkeypatch):
    monkeypatch.setattr(render, "unavailable_reason", lambda: "no EGL display here")
    profile = _tiny_profile(tmp_path)
    profile = Profile("test", (), (), profile.sweep_file, profile.renders)
    assert build_report(tmp_path / "out", profile, log=lambda _: None) == 0
    assert "Renders skipped: no EGL display here." in (tmp_path / "out" / "report.md").read_text()
    assert not list((tmp_path / "out").glob("render_*.png"))


def test_second_report_reuses_the_cached_sweep(tiny_report, tmp_path):
    _, out = tiny_report
    text = (out / "report.md").read_text()
    assert "3 points: 3 run now, 0 from the cache" in text
    shutil.copytree(out / "sweep", tmp_path / "again" / "sweep")
    profile = _tiny_profile(tmp_path)
    again = Profile("test", (), (), profile.sweep_file, ())
    assert build_report(tmp_path / "again", again, log=lambda _: None) == 0
    assert "3 points: 0 run now, 3 from the cache" in (tmp_path / "again" / "report.md").read_text()


def test_report_command_rejects_an_unknown_flag_with_exit_2():
    done = subprocess.run([sys.executable, "-m", "flipbench.cli", "report", "--fast"],
                          check=False, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "Traceback" not in done.stderr


@pytest.mark.slow
def test_quick_report_from_the_command_line(tmp_path):
    done = subprocess.run([sys.executable, "-m", "flipbench.cli", "report", "--quick", "--out", str(tmp_path)],
                          check=False, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "index.html").exists() and (tmp_path / "threshold.csv").exists()
    markdown = (tmp_path / "report.md").read_text()
    headline = markdown[markdown.index("## Headline"):markdown.index("### Cross-checks")]
    assert all(word in headline for word in ("**Speed.** dense_blob on C++", "**Accuracy**", "**Verdict.**"))
    from browser_check import chromium, layout_problems, page_layout

    if chromium() is not None:  # the quick report as a reader's browser shows it
        for width in (1280, 800):
            assert layout_problems(page_layout(tmp_path / "index.html", width=width)) == []


def test_paragraph_says_when_one_point_is_cheapest_and_most_accurate():
    records = [_record([["domain.refine", "0.5"]], 10.0, 0.3),
               _record([["domain.refine", "0.25"]], 1.0, 0.2),
               _record([["domain.refine", "1.0"]], 40.0, 0.5)]
    (study,) = pareto.studies_from_records(records)
    text = pareto.paragraph(study)
    assert "one point, domain.refine=0.25, is both the cheapest and the most accurate" in text
    assert "domain.refine=1.0 instead of 0.5 costs 4x as much per simulated second" in text
    assert "1 of 3 points are on the front" in text


# --------------------------------------------------------------------------- the page as a reader sees it


@pytest.mark.parametrize("width", [1280, 760])
def test_report_page_in_a_headless_browser_loads_every_image_and_clips_no_table(tiny_report, width):
    from browser_check import chromium, layout_problems, page_layout

    if chromium() is None:
        pytest.skip("chromium is not installed (apt-get install chromium; .ci/run installs it)")
    _, out = tiny_report
    layout = page_layout(out / "index.html", width=width)
    figures = (out / "index.html").read_text().count("<figure>")
    assert len(layout["images"]) == figures > 0 and len(layout["tables"]) > 5
    assert layout_problems(layout) == []


def test_report_has_contents_links_and_renders_in_a_grid(tiny_report):
    _, out = tiny_report
    page = (out / "index.html").read_text()
    links = re.findall(r'<li class="l\d"><a href="#([\w\-]+)">', page)
    assert "headline" in links and "provenance" in links
    assert all(f'id="{anchor}"' in page for anchor in links)
    if render.unavailable_reason() is None:
        grid = page[page.index('<div class="grid">'):]
        assert grid[:grid.index("</div>")].count("<figure>") == 2


def test_report_files_honour_the_umask(tiny_report):
    _, out = tiny_report
    modes = {p.name: p.stat().st_mode & 0o777 for p in out.iterdir() if p.is_file()}
    mask = os.umask(0o022)
    os.umask(mask)
    assert modes["index.html"] == 0o666 & ~mask and set(modes.values()) == {0o666 & ~mask}


def test_identical_curves_get_a_visible_legend_entry():
    from flipbench.report import plots

    labels = plots.legend_labels({"off": [1.0, 1.2], "always": [1.0, 1.1], "adaptive": [1.0, 1.2],
                                  "local": [1.0, 1.1001]})
    assert labels == {"off": ("off", "-"), "always": ("always", "-"),
                      "adaptive": ("adaptive (identical to off)", "--"), "local": ("local (overlaps always)", "--")}


def test_a_log_axis_within_one_decade_still_has_numbers():
    import matplotlib.pyplot as plt
    from flipbench.report import plots

    fig, ax = plt.subplots()
    ax.plot([2.0, 3.0, 4.5], [1, 2, 3])
    ax.set_xscale("log")
    plots.label_log_axis(ax, "x")
    fig.canvas.draw()
    shown = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
    plt.close(fig)
    assert len(shown) >= 2, shown


def test_headline_answers_speed_accuracy_and_verdict_for_the_main_cpp_case():
    from flipbench.report import headline

    def as_python(name, case, particles, threads=None):  # stands in for C++: the headline logic is tested
        return make_solver("python", case, particles, threads=threads)

    spec = ThresholdSpec(BLOB, "cpp", TINY_BLOB, "5^3 cells", repeats=2)
    result = threshold.run_threshold(spec, as_python)
    mode = "density_correction.mode"
    sweep = [{"point": {"study": "dam_break_2d", "solver": "cpp", "labels": [["transfer.scheme", "flip"],
                                                                             [mode, m]],
                        "overrides": ["transfer.scheme=flip", f"{mode}={m}"]},
              "result": {"err_martin_moyce_1952_front": e}} for m, e in (("off", 0.3), ("always", 0.2),
                                                                          ("adaptive", 0.25))]
    speed, accuracy, verdict = headline.headline_lines([result], sweep, "dense_blob")
    s = result.speedup("adaptive")
    assert speed.startswith("**Speed.** dense_blob on C++") and f"{100 * s.median:+.1f} %" in speed
    assert "% of adaptive steps" in speed and "(100 % for always)" in speed
    rho = [result.modes[m].sampled.worst("rho_max") for m in ("off", "always", "adaptive")]
    assert "max ρ/ρ0 " + " / ".join(f"{v:.3f}" for v in rho) in accuracy
    assert "Martin & Moyce" in accuracy and "0.3 / 0.2 / 0.25" in accuracy
    assert "+20.84 %" in verdict and any(w in verdict for w in ("consistent", "smaller", "larger"))


def test_report_provenance_keeps_the_commit_state_taken_at_its_start():
    """A report written into the repository must not count its own output as uncommitted changes."""
    from flipbench.report import metadata

    at_start = {"commit": "abc123", "dirty": False, "branch": "main"}
    info = metadata.collect(threads=None, load_at_start="0.1 / 0.1 / 0.1", git_at_start=at_start)
    assert info["git"] == at_start
    assert metadata.collect(threads=None)["git"] == metadata.git_now()
