"""The HTML report: valid, self-contained, sections for the data given, written atomically;
the comparison it draws equals the scored metric; ``cutforce report`` on a user's files."""

from __future__ import annotations

import base64
import dataclasses
import math
from collections import Counter
from html.parser import HTMLParser

import numpy as np
import pytest
from click.testing import CliRunner

from cutforce import cli, estimation
from cutforce.estimation import (
    CutComparison,
    FrictionChoice,
    SpindleSweepRecord,
    SpindleSweepResult,
    compare_cut,
    select_friction,
)
from cutforce.evaluation import compared_signals, error_std
from cutforce.friction import load_friction, save_friction
from cutforce.identification import identify, read_stage_file, save_stage
from cutforce.identification.stage_file import load_stage
from cutforce.io import save_trace
from cutforce.reporting import Provenance, figures, render_report, sweep_from, write_report
from cutforce.simulation import catalog_machine, load_preset, simulate
from cutforce.studies import run_seed

SPEED = 7000.0
DURATION = 0.15  # s of full engagement: short, still ~35 tooth passes at 7000 min^-1
METHODS = ("thrust", "medob")
SECTIONS = ("notes", "identification", "parameters", "friction", "estimates",
            "error-vs-speed", "provenance")
VOID = {"meta", "img", "br", "hr", "link", "input", "source", "col", "area", "base", "wbr"}


class Page(HTMLParser):
    """Collects what a self-contained page may and may not hold; checks tag nesting."""

    def __init__(self, text: str) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.tags: Counter[str] = Counter()
        self.ids: list[str] = []
        self.srcs: list[str] = []
        self.hrefs: list[str] = []
        self.doctype = ""
        self.feed(text)
        self.close()

    def handle_decl(self, decl: str) -> None:
        self.doctype = decl

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.tags[tag] += 1
        for key, into in (("id", self.ids), ("src", self.srcs), ("href", self.hrefs)):
            if a.get(key) is not None:
                into.append(str(a[key]))
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag: str) -> None:
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:] or 'nothing'}")
        else:
            self.stack.pop()


def check_page(text: str) -> Page:
    """Assert valid nesting and self-containment; return the parsed page."""
    page = Page(text)
    assert page.doctype.lower() == "doctype html"
    assert page.errors == []
    assert page.stack == []
    assert page.tags["html"] == page.tags["head"] == page.tags["body"] == 1
    assert 'src="http' not in text
    assert "url(http" not in text
    assert page.tags["script"] == 0
    assert page.tags["link"] == 0
    assert page.tags["iframe"] == 0
    for src in page.srcs:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(set(page.ids)) == len(page.ids)
    for href in page.hrefs:  # only links within the page
        assert href.startswith("#"), href
        assert href[1:] in page.ids, href
    return page


def sections(page: Page) -> set[str]:
    return {i for i in page.ids if i in SECTIONS}


# -- inputs: a small but real chain (simulate → identify → friction maps → estimates) ---------


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    cfg = load_preset("paper2016")
    machine = catalog_machine(cfg)
    fit = identify(simulate(cfg, "sweep", seed=0).without_truth(), machine, model="auto")
    stage = fit.to_stage()
    idle = [simulate(cfg, "idle", spindle_speed=SPEED, run=k, seed=run_seed(0, SPEED, k),
                     duration=DURATION).without_truth() for k in range(1, 6)]
    cut = simulate(cfg, "cut", spindle_speed=SPEED, run=6, seed=run_seed(0, SPEED, 6),
                   duration=DURATION)
    maps = {}
    for method in METHODS:
        for lag in (False, True):
            settings = estimation.EstimatorSettings.for_machine(machine, method, lag)
            maps[(method, lag)] = estimation.build_friction_map(idle, stage, settings)
    choices = {k: FrictionChoice(v, f"{k[0]}-{'lag' if k[1] else 'raw'}.parquet")
               for k, v in maps.items()}
    case = compare_cut(cut, stage, methods=METHODS, friction=choices, machine=machine,
                       label="cut <7000>.parquet", flutes=cfg.cutting.flutes)
    return {"cfg": cfg, "machine": machine, "fit": fit, "stage": stage, "idle": idle,
            "cut": cut, "maps": maps, "case": case}


def synthetic_sweep(methods=("thrust", "dob", "medob"), speeds=(2000.0, 7000.0, 12000.0)):
    """A spindle-sweep result with made-up numbers (the figure needs no simulation)."""
    records = []
    for speed in speeds:
        for lag in (False, True):
            for i, m in enumerate(methods):
                records.append(SpindleSweepRecord(
                    spindle_speed=speed, method=m, lag_compensation=lag,
                    error_std=1.0 + i + (0 if lag else 2) + speed / 1e4, estimate_std=5.0,
                    reference_std=4.0, tooth_pass_frequency=speed / 30.0,
                    friction_deviation=(6.0, 5.0, 4.0, 3.9, 4.1), cut_window=(0.5, 1.5)))
    return SpindleSweepResult(preset="paper2016", records=tuple(records), cut_duration=None,
                              seed=0)


# -- the comparison ---------------------------------------------------------------------------


def test_compare_cut_scores_every_configuration_on_logged_signals_only(chain):
    case: CutComparison = chain["case"]
    assert case.methods == METHODS
    assert case.lag_settings == (False, True)
    assert case.spindle_speed == SPEED
    assert case.tooth_pass_frequency == pytest.approx(SPEED / 60 * 2)
    assert case.window == tuple(chain["cut"].meta.extra["cut_window"])
    assert case.feed_rate == pytest.approx(abs(chain["cut"].meta.feed_rate), rel=0.02)
    for r in case.runs:
        assert r.error_std is not None
        assert 0 < r.error_std < 20
        assert r.friction_label.endswith(".parquet")
    medob = case.run("medob", True).error_std
    assert medob < case.run("thrust", True).error_std  # measured ~1 N vs ~6 N
    assert medob < case.run("medob", False).error_std  # lag compensation helps at 7000
    # the truth never reaches an estimate: a trace whose force_true is garbage scores the same
    poisoned = dataclasses.replace(chain["cut"], force_true=np.full(len(chain["cut"]), 1e9))
    again = compare_cut(poisoned, chain["stage"], methods=("medob",), lag_settings=(True,),
                        friction={("medob", True): FrictionChoice(chain["maps"]["medob", True],
                                                                  "m")},
                        machine=chain["machine"])
    assert again.run("medob", True).error_std == medob


def test_compared_signals_are_what_error_std_measures(chain):
    for r in chain["case"].runs:
        t, est, ref = compared_signals(r.estimate, chain["case"].window)
        assert t[0] >= chain["case"].window[0]
        assert t[-1] <= chain["case"].window[1]
        assert ref is not None
        # cropped estimate (window ± 0.1 s) filters like the full one inside the window
        assert float(np.std(est - ref)) == pytest.approx(r.error_std, rel=1e-3)
        assert error_std(r.estimate, chain["case"].window) == pytest.approx(r.error_std,
                                                                           rel=1e-3)


def test_estimates_are_cropped_around_the_window(chain):
    est = chain["case"].run("medob", True).estimate
    w0, w1 = chain["case"].window
    assert est.time[0] >= w0 - 0.1 - 1e-9
    assert est.time[-1] <= w1 + 0.1 + 1e-9
    assert len(est) < len(chain["cut"])


def test_select_friction_takes_only_the_map_made_for_the_estimator(chain):
    maps = {f"{m}-{lag}": fm for (m, lag), fm in chain["maps"].items()}
    feed = chain["case"].feed_rate
    got = select_friction(maps, "medob", False, feed)
    assert got is not None
    assert got.label == "medob-False"
    assert select_friction(maps, "dob", True, feed) is None  # no DOB map: none, not MEDOB's
    assert select_friction(maps, "medob", True, 3.0 * feed) is None  # another feed rate
    assert select_friction(maps, "medob", True, None).label == "medob-True"
    assert select_friction({}, "medob", True, feed) is None


def test_select_friction_takes_the_nearest_feed_not_the_first_within_tolerance(chain):
    # `cutforce report --friction demo/friction`: the maps of 10 000 and 12 000 min^-1 are both
    # within 20 % of a 12 000 min^-1 cut's feed; the first in file order used to win
    fm = chain["maps"]["medob", True]
    feed = fm.feed_speed

    def at(scale):
        made = dataclasses.replace(fm.provenance, motions=tuple(
            dataclasses.replace(m, feed_speed=m.feed_speed * scale) for m in fm.provenance.motions))
        return dataclasses.replace(fm, provenance=made)

    slower, same = at(1.0 / 1.2), at(1.0)
    for order in ({"10000": slower, "12000": same}, {"12000": same, "10000": slower}):
        assert select_friction(order, "medob", True, feed).label == "12000"
    assert select_friction({"10000": slower, "12000": same}, "medob", True,
                           0.9 * feed).label == "10000"  # nearer 10 000's feed
    unknown = dataclasses.replace(fm, provenance=dataclasses.replace(
        fm.provenance, motions=(), feed_speeds=()))
    assert select_friction({"?": unknown, "10000": slower}, "medob", True, feed).label == "10000"
    assert select_friction({"?": unknown}, "medob", True, feed).label == "?"


# -- the page ---------------------------------------------------------------------------------


def test_full_report_is_valid_self_contained_html_with_every_section(chain, tmp_path):
    path = write_report(
        tmp_path / "report.html", fit=chain["fit"], stage=chain["stage"],
        friction={"7000 medob": chain["maps"]["medob", True]}, estimates=[chain["case"]],
        sweep_result=synthetic_sweep(), provenance=Provenance(command="cutforce test",
                                                               seeds={"sweep": 0}),
        notes=["a note"],
    )
    text = path.read_text(encoding="utf-8")
    page = check_page(text)
    assert sections(page) == set(SECTIONS)
    # fit, friction per run, friction per feed (one map: not drawn), time, spectrum, Fig. 19
    assert page.tags["img"] == 5
    assert "cut &lt;7000&gt;.parquet" in text
    assert "<7000>" not in text
    assert "What the estimators saw" in text
    assert "force_true" in text
    assert "cutforce test" in text
    assert list(tmp_path.iterdir()) == [path]


@pytest.fixture(scope="module")
def stage_file(chain, tmp_path_factory):
    path = save_stage(chain["fit"], tmp_path_factory.mktemp("stage") / "stage.toml")
    return read_stage_file(path)


@pytest.mark.parametrize("given", ["nothing", "fit", "stage", "friction", "estimates", "sweep"])
def test_sections_appear_only_for_the_data_given(chain, stage_file, given):
    data = {
        "fit": {"fit": chain["fit"]},
        "stage": {"stage": stage_file},
        "friction": {"friction": {"a": chain["maps"]["medob", True],
                                  "b": chain["maps"]["thrust", False]}},
        "estimates": {"estimates": [chain["case"]]},
        "sweep": {"sweep_result": synthetic_sweep()},
        "nothing": {},
    }[given]
    expected = {
        "nothing": set(), "fit": {"identification", "parameters"}, "stage": {"parameters"},
        "friction": {"friction"}, "estimates": {"estimates"}, "sweep": {"error-vs-speed"},
    }[given] | {"provenance"}
    page = check_page(render_report(**data))
    assert sections(page) == expected
    if given == "friction":
        assert page.tags["img"] == 2  # per run, and the maps of both feeds together


def test_stage_file_parameters_show_uncertainties(stage_file):
    text = render_report(stage=stage_file)
    assert "motor_dead_time" in text
    assert "ms" in text
    assert "± " in text  # uncertainties from the stage file


def test_failed_render_leaves_nothing_and_keeps_the_old_report(chain, tmp_path, monkeypatch):
    target = tmp_path / "report.html"
    target.write_text("old report", encoding="utf-8")

    def broken(case):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(figures, "time_png", broken)
    with pytest.raises(RuntimeError, match="figure failed"):
        write_report(target, estimates=[chain["case"]])
    assert target.read_text(encoding="utf-8") == "old report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]


def test_failed_write_leaves_no_temporary_file(tmp_path, monkeypatch):
    import cutforce.io.atomic as atomic

    def no_rename(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", no_rename)
    with pytest.raises(OSError, match="disk full"):
        write_report(tmp_path / "report.html")
    assert list(tmp_path.iterdir()) == []


def test_missing_directory_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_report(tmp_path / "nowhere" / "report.html")


def test_sweep_from_scored_cuts_needs_two_speeds(chain):
    case = chain["case"]
    assert sweep_from([case], "m") is None
    other = dataclasses.replace(case, spindle_speed=12000.0, label="other")
    result = sweep_from([case, other], "m")
    assert result is not None
    assert result.spindle_speeds == (SPEED, 12000.0)
    assert result.error(SPEED, "medob", True) == case.run("medob", True).error_std
    assert "error-vs-speed" in sections(check_page(render_report(sweep_result=result)))


# -- cutforce report on a user's files ----------------------------------------------------------


@pytest.fixture(scope="module")
def user_files(chain, tmp_path_factory):
    """What a user has after cutforce identify and cutforce friction: files only."""
    d = tmp_path_factory.mktemp("user")
    n = chain["cfg"].nominal
    (d / "machine.toml").write_text(
        f"[drive]\ntorque_constant = {n.torque_constant!r}\nscrew_lead = {n.screw_lead!r}\n"
        f"current_loop_bandwidth = {n.omega_cc!r}\n[signals]\nsample_period = 5e-05\n",
        encoding="utf-8")
    save_trace(simulate(chain["cfg"], "sweep", seed=0).without_truth(), d / "sweep.parquet")
    save_stage(chain["fit"], d / "stage.toml", source="identified from sweep.parquet")
    save_trace(chain["cut"], d / "cut.parquet")  # with force_true: the report must drop it
    (d / "maps").mkdir()
    for (method, lag), fm in chain["maps"].items():
        save_friction(fm, d / "maps" / f"{method}-{'lag' if lag else 'raw'}.parquet")
    return d


def invoke(*args: str):
    return CliRunner().invoke(cli.main, ["report", *args])


def test_report_command_reproduces_the_scores_from_files(chain, user_files, tmp_path):
    d = user_files
    out = tmp_path / "r.html"
    result = invoke("--machine", str(d / "machine.toml"), "--stage", str(d / "stage.toml"),
                    "--sweep", str(d / "sweep.parquet"), "--friction", str(d / "maps"),
                    str(d / "cut.parquet"), "-o", str(out))
    assert result.exit_code == 0, result.output
    page = check_page(out.read_text(encoding="utf-8"))
    assert sections(page) == set(SECTIONS) - {"notes", "error-vs-speed"}  # one speed only
    for method in METHODS:
        for lag in (False, True):
            err = chain["case"].run(method, lag).error_std
            assert f"{err:.2f}" in result.stdout
    assert "kalman" not in result.stdout  # the maps were made for thrust and MEDOB only
    assert "report: " in result.stdout


def test_report_command_without_maps_warns_and_without_a_fitting_map_fails(user_files, tmp_path):
    d = user_files
    base = ["--machine", str(d / "machine.toml"), "--stage", str(d / "stage.toml")]
    result = invoke(*base, "--method", "medob", "--lag", "on", str(d / "cut.parquet"),
                    "-o", str(tmp_path / "a.html"))
    assert result.exit_code == 0, result.output
    assert "no --friction map" in result.stderr
    result = invoke(*base, "--friction", str(d / "maps" / "medob-lag.parquet"), "--method",
                    "dob", str(d / "cut.parquet"), "-o", str(tmp_path / "b.html"))
    assert result.exit_code == 1
    assert "no friction map for dob" in result.stderr
    assert not (tmp_path / "b.html").exists()
    result = invoke(*base, "--method", "nope", "-o", str(tmp_path / "c.html"))
    assert result.exit_code == 2
    assert "unknown method" in result.stderr


def test_report_command_with_the_stage_only_has_parameters_and_provenance(user_files, tmp_path):
    d = user_files
    out = tmp_path / "p.html"
    result = invoke("--machine", str(d / "machine.toml"), "--stage", str(d / "stage.toml"),
                    "-o", str(out))
    assert result.exit_code == 0, result.output
    assert sections(check_page(out.read_text(encoding="utf-8"))) == {"parameters",
                                                                     "provenance"}


def test_report_command_help_documents_the_interface():
    result = CliRunner().invoke(cli.main, ["report", "--help"])
    assert result.exit_code == 0
    for word in ("--machine", "--stage", "--sweep", "--friction", "--method", "--lag",
                 "--window", "CUT", "Friction:", "provenance"):
        assert word in result.stdout


def test_friction_map_file_round_trip_keeps_what_selection_reads(chain, tmp_path):
    fm = chain["maps"]["medob", False]
    loaded = load_friction(save_friction(fm, tmp_path / "m.parquet"))
    got = select_friction({"m": loaded}, "medob", False, chain["case"].feed_rate)
    assert got is not None
    assert math.isclose(float(np.nansum(loaded.positive)), float(np.nansum(fm.positive)))


def test_loaded_stage_carries_the_chain_kalman_needs(chain, user_files):
    stage = load_stage(user_files / "stage.toml")
    assert stage.chain is not None
    assert stage.chain.n_elements == chain["fit"].n_masses
