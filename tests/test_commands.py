"""``cutforce friction`` and ``cutforce estimate`` end to end on foreign CNC exports.

The virtual machine's traces are written the way a CNC would export them: own column names,
time in µs and encoder counts as int64, current in mA, table position in nm, and a machine
file whose ``[signals]`` table maps them. Then the user's chain runs on the command line:
``identify`` (sweep) → ``friction`` (5 idle runs) → ``estimate`` (cuts). Bad inputs must
give one ``error: ...`` line naming the file, exit code 1 and no output file.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from cutforce import cli, estimation
from cutforce.estimation.friction import stage_fingerprint
from cutforce.evaluation import error_std, score
from cutforce.evaluation.metrics import longest_run
from cutforce.friction import load_friction
from cutforce.identification import identify, save_stage
from cutforce.identification.stage_file import read_stage_file
from cutforce.io import save_trace
from cutforce.machine import load_machine
from cutforce.simulation import load_preset, simulate
from cutforce.trace import Trace, TraceMeta

COUNT = 2.0 * math.pi / 131072  # rad per motor-encoder count (17 bit)
SPEED = 7000.0  # min^-1
FULL = 0.2  # s of full engagement per run: short traces, fast tests

MACHINE = f"""name = "test axis"
[drive]
torque_constant = 0.40
screw_lead = 0.005
current_loop_bandwidth = 4000.0
[encoders]
motor_counts_per_rev = 131072
linear_resolution = 20e-9
[signals]
sample_period = 50e-6
time = {{ column = "t_us", scale = 1e-6 }}
current = {{ column = "iq_mA", scale = 1e-3 }}
motor_angle = {{ column = "enc_cnt", scale = {COUNT!r} }}
table_position = {{ column = "lin_nm", scale = 1e-9 }}
"""
REFERENCE = 'force = { column = "fx_N" }\n'


def export_columns(trace: Trace) -> dict[str, np.ndarray]:
    """A CNC export of a trace: µs and counts as int64, mA, nm, the dynamometer in N."""
    columns = {
        "t_us": np.rint(trace.time * 1e6).astype(np.int64),
        "iq_mA": trace.current * 1e3,
        "enc_cnt": np.rint(trace.motor_angle / COUNT).astype(np.int64),
        "lin_nm": np.rint(trace.table_position * 1e9).astype(np.int64),
    }
    if trace.force_measured is not None:
        columns["fx_N"] = trace.force_measured
    return columns


def write_export(
    path: Path,
    columns: dict[str, np.ndarray],
    cells: dict[tuple[str, int], str] | None = None,
) -> Path:
    """Write columns as CSV; ``cells[(column, i)]`` replaces the text of sample i."""
    text = {name: [repr(v) for v in values.tolist()] for name, values in columns.items()}
    for (name, i), value in (cells or {}).items():
        text[name][i] = value
    rows = zip(*text.values(), strict=True)
    path.write_text(",".join(text) + "\n" + "".join(",".join(r) + "\n" for r in rows))
    return path


def row_of(i: int) -> str:
    """The row an error names for sample i (line 1 is the header)."""
    return f"row {i + 2}"


def invoke(*args: object) -> object:
    # a wide console, so that rich tables do not wrap the names the tests look for
    return CliRunner(env={"COLUMNS": "400"}).invoke(cli.main, [str(a) for a in args])


def assert_one_error(result: object, *fragments: str) -> None:
    assert result.exit_code == 1, result.output + result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


# -- the chain, once per module ----------------------------------------------------------------


@pytest.fixture(scope="module")
def chain(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """Machine files, exports, the identified stage file and the MEDOB friction map."""
    root = tmp_path_factory.mktemp("commands")
    cfg = load_preset("paper2016")
    machine = root / "machine.toml"
    machine.write_text(MACHINE + REFERENCE)
    no_reference = root / "machine-noref.toml"
    no_reference.write_text(MACHINE)
    other = root / "other-machine.toml"
    other.write_text(MACHINE.replace("torque_constant = 0.40", "torque_constant = 0.55"))

    sweep = simulate(cfg, "sweep", seed=1, duration=4.0)
    columns = export_columns(sweep)
    columns["fx_N"] = np.zeros(len(sweep))  # the dynamometer is mounted, nothing cuts
    write_export(root / "sweep.csv", columns)
    result = invoke("identify", root / "sweep.csv", "--machine", machine,
                    "-o", root / "stage.toml")
    assert result.exit_code == 0, result.output + result.stderr

    idle, idle_traces = [], []
    for k in range(1, 6):
        run = simulate(cfg, "idle", spindle_speed=SPEED, run=k, seed=100 + k, duration=FULL)
        idle.append(write_export(root / f"idle{k}.csv", export_columns(run)))
        idle_traces.append(run)
    cuts = [simulate(cfg, "cut", spindle_speed=SPEED, run=6 + k, seed=106 + k, duration=FULL)
            for k in range(2)]
    cut_files = [write_export(root / f"cut{k + 1}.csv", export_columns(c))
                 for k, c in enumerate(cuts)]
    friction = invoke("friction", *idle, "--machine", machine, "--stage", root / "stage.toml",
                      "-o", root / "friction.parquet")
    assert friction.exit_code == 0, friction.output + friction.stderr
    return SimpleNamespace(
        root=root, cfg=cfg, machine=machine, no_reference=no_reference, other=other,
        stage=root / "stage.toml", idle=idle, idle_traces=idle_traces,
        friction=root / "friction.parquet",
        friction_result=friction, cuts=cuts, cut_files=cut_files,
    )


def estimate_args(chain: SimpleNamespace, *inputs: object, friction: bool = True) -> list:
    args = ["estimate", *inputs, "--machine", chain.machine, "--stage", chain.stage]
    return [*args, "--friction", chain.friction] if friction else args


# -- friction ------------------------------------------------------------------------------------


def test_friction_builds_the_map_from_foreign_idle_runs(chain):
    out = chain.friction_result.output
    assert out.count("│ discarded") == 2
    assert out.count("│ kept") == 3
    for path in chain.idle:
        assert path.name in out
    fmap = load_friction(chain.friction)
    assert fmap.method == "medob"
    assert fmap.discarded == (1, 2)
    # a foreign trace carries no feed rate: the map took it from the speed (7 mm/s here)
    traces = estimation.read_traces(chain.idle, load_machine(chain.machine), reference=False)
    assert all(t.meta.feed_rate is None for t in traces)
    made = fmap.provenance
    assert np.allclose(made.feed_speeds, 7e-3, rtol=0.15)
    cruise = [m.feed_speed for m in made.motions]
    assert np.allclose(cruise, 7e-3, rtol=0.03)
    assert made.inputs == tuple(str(p) for p in chain.idle)
    assert made.lag_compensation is True
    assert made.stage == str(chain.stage)
    kept = fmap.per_run_deviation[2:]
    assert np.all(np.isfinite(fmap.per_run_deviation))
    assert np.all(kept < 8.0)
    assert f"{kept[0]:.3g}" in out
    low, high = fmap.coverage(1)
    cut = chain.cuts[0]
    w0, w1 = cut.meta.extra["cut_window"]
    inside = (cut.time >= w0) & (cut.time <= w1)
    assert low <= cut.table_position[inside].min()
    assert cut.table_position[inside].max() <= high


@pytest.fixture(scope="module")
def bad_idle(chain) -> dict[str, Path]:
    """Idle runs that must be refused, next to good ones."""
    root, cfg = chain.root, chain.cfg
    run = simulate(cfg, "idle", spindle_speed=SPEED, run=3, seed=103, duration=FULL)
    columns = export_columns(run)
    files = {}
    files["missing"] = write_export(root / "idle-missing.csv",
                                    {k: v for k, v in columns.items() if k != "enc_cnt"})
    backwards = {k: (v if k == "t_us" else v[::-1]) for k, v in columns.items()}
    files["backwards"] = write_export(root / "idle-backwards.csv", backwards)
    shifted = {**columns, "lin_nm": columns["lin_nm"] + 100_000_000}  # 100 mm further
    files["shifted"] = write_export(root / "idle-shifted.csv", shifted)
    slow = simulate(cfg, "idle", spindle_speed=4000.0, run=3, seed=103, duration=FULL)
    files["slow"] = write_export(root / "idle-slow.csv", export_columns(slow))
    still = {**columns, "lin_nm": np.full_like(columns["lin_nm"], columns["lin_nm"][0]),
             "enc_cnt": np.full_like(columns["enc_cnt"], columns["enc_cnt"][0])}
    files["still"] = write_export(root / "idle-still.csv", still)
    files["nan"] = write_export(root / "idle-nan.csv", columns, {("iq_mA", 300): "nan"})
    files["period"] = write_export(root / "idle-period.csv",
                                   {k: v[::2] for k, v in columns.items()})
    return files


@pytest.mark.parametrize(
    ("case", "fragments"),
    [
        ("missing", ["idle-missing.csv", "'enc_cnt' of signals.motor_angle not found",
                     "present: 't_us', 'iq_mA', 'lin_nm'"]),
        ("backwards", ["do not share a trajectory", "idle-backwards.csv moves towards -x",
                       "idle1.csv moves towards +x"]),
        ("shifted", ["towards +x they pass different positions", "idle-shifted.csv [110."]),
        ("slow", ["feed speeds differ", "idle-slow.csv 4 mm/s", "idle1.csv 7 mm/s"]),
        ("still", ["idle-still.csv: the table does not move"]),
        ("nan", ["idle-nan.csv: NaN in column 'iq_mA' at " + row_of(300)]),
        ("period", ["idle-period.csv", "sampled every 100 µs", "sample_period is 50 µs"]),
    ],
)
def test_friction_refuses_bad_idle_runs(chain, bad_idle, case, fragments, tmp_path):
    out = tmp_path / "friction.parquet"
    runs = [*chain.idle[:2], bad_idle[case], *chain.idle[3:]]
    result = invoke("friction", *runs, "--machine", chain.machine, "--stage", chain.stage,
                    "-o", out)
    assert_one_error(result, *fragments)
    assert list(tmp_path.iterdir()) == []


def test_friction_refuses_bad_settings(chain, tmp_path):
    out = tmp_path / "friction.parquet"
    common = ["--stage", chain.stage, "-o", out]
    assert_one_error(invoke("friction", *chain.idle, "--machine", chain.other, *common),
                     str(chain.stage), "catalog.torque_constant")
    assert_one_error(invoke("friction", *chain.idle, "--machine", chain.machine, "--discard",
                            5, *common), "5 are to be discarded")
    assert_one_error(invoke("friction", *chain.idle, "--machine", tmp_path / "none.toml",
                            *common), "machine file not found")
    assert list(tmp_path.iterdir()) == []
    usage = invoke("friction", *chain.idle, "--machine", chain.machine, "--stage", chain.stage,
                   "-o", tmp_path / "friction.csv")
    assert usage.exit_code == 2
    assert "a friction map is a .parquet file" in usage.stderr


# -- estimate ------------------------------------------------------------------------------------


def test_estimate_writes_time_force_reference_valid(chain, tmp_path):
    csv, parquet = tmp_path / "cut.csv", tmp_path / "cut.parquet"
    result = invoke(*estimate_args(chain, chain.cut_files[0]), "-o", csv)
    assert result.exit_code == 0, result.output + result.stderr
    assert result.stderr == ""
    assert invoke(*estimate_args(chain, chain.cut_files[0]), "-o", parquet).exit_code == 0
    written = estimation.load_estimate(csv).columns
    assert list(written) == ["time", "force", "force_measured", "valid", "friction_margin"]
    assert csv.read_text().splitlines()[0] == "time,force,force_measured,valid,friction_margin"
    back = estimation.load_estimate(parquet)
    for name, values in written.items():  # CSV and Parquet hold the same numbers
        np.testing.assert_array_equal(values, back.columns[name])
    assert back.columns["valid"].dtype == bool
    estimate = back.to_estimate()
    cut = chain.cuts[0]
    # time: when the force acted, on the input's clock (the delay of 0.75 ms removed)
    assert estimate.delay == pytest.approx(15 * 50e-6)
    np.testing.assert_allclose(estimate.time, cut.time - estimate.delay, atol=1e-12)
    np.testing.assert_array_equal(estimate.force_measured[15:], cut.force_measured[:-15])
    assert 0.8 < estimate.valid.mean() < 1.0
    np.testing.assert_array_equal(estimate.friction_margin, written["friction_margin"])
    # the paper's metric, on the full-engagement window and over the valid span
    cut_error = error_std(estimate, tuple(cut.meta.extra["cut_window"]))
    _, peak, span_error = score(estimate)
    assert cut_error < 5.0
    assert span_error < 5.0
    assert peak > 50.0
    assert f"{span_error:.3g}" in result.output
    assert "error std" in result.output


def test_estimate_lag_compensation_matters_and_must_match_the_map(chain, tmp_path):
    without = tmp_path / "friction-nolag.parquet"
    made = invoke("friction", *chain.idle, "--machine", chain.machine, "--stage", chain.stage,
                  "--no-lag-compensation", "-o", without)
    assert made.exit_code == 0, made.stderr
    mismatch = invoke(*estimate_args(chain, chain.cut_files[0]), "--no-lag-compensation",
                      "-o", tmp_path / "a.parquet")
    assert_one_error(mismatch, str(chain.friction), "made with phase-lag compensation",
                     "build the map again with --no-lag-compensation")
    args = ["estimate", chain.cut_files[0], "--machine", chain.machine, "--stage", chain.stage]
    assert invoke(*args, "--friction", without, "--no-lag-compensation",
                  "-o", tmp_path / "nolag.parquet").exit_code == 0
    lag = invoke(*args, "--friction", chain.friction, "-o", tmp_path / "lag.parquet")
    assert lag.exit_code == 0
    window = tuple(chain.cuts[0].meta.extra["cut_window"])
    errors = {name: error_std(estimation.load_estimate(tmp_path / f"{name}.parquet")
                              .to_estimate(), window) for name in ("lag", "nolag")}
    # paper Fig. 19: phase-lag compensation lowers the error (here about 1.1 vs 6.6 N)
    assert errors["lag"] < 5.0
    assert errors["nolag"] > 2.0 * errors["lag"]
    assert not (tmp_path / "a.parquet").exists()


def test_estimate_refuses_a_map_of_another_method(chain, tmp_path):
    result = invoke(*estimate_args(chain, chain.cut_files[0]), "--method", "dob",
                    "-o", tmp_path / "a.csv")
    assert_one_error(result, "made with method 'medob'", "--method dob")
    assert not (tmp_path / "a.csv").exists()


def test_estimate_kalman_with_its_own_friction_map(chain, tmp_path):
    fmap = tmp_path / "friction-kalman.parquet"
    made = invoke("friction", *chain.idle, "--machine", chain.machine, "--stage", chain.stage,
                  "--method", "kalman", "-o", fmap)
    assert made.exit_code == 0, made.stderr
    out = tmp_path / "kalman.parquet"
    result = invoke("estimate", chain.cut_files[0], "--machine", chain.machine, "--stage",
                    chain.stage, "--friction", fmap, "--method", "kalman", "-o", out)
    assert result.exit_code == 0, result.stderr
    estimate = estimation.load_estimate(out).to_estimate()
    assert estimate.method == "kalman"
    assert error_std(estimate, tuple(chain.cuts[0].meta.extra["cut_window"])) < 5.0


def test_identify_with_tooth_pass_calibrates_medob_and_the_chain_uses_it(chain, tmp_path):
    stage = tmp_path / "calibrated.toml"
    made = invoke("identify", chain.root / "sweep.csv", "--machine", chain.machine,
                  "--tooth-pass", "200,400", "-o", stage)
    assert made.exit_code == 0, made.stderr
    assert "calibration: MEDOB" in made.output
    # per tooth pass: both observers' force-free output on the sweep and which to use
    assert "which observer for which tooth pass" in made.output
    table = made.output.split("which observer for which tooth pass", 1)[1]
    cells = [[c.strip() for c in line.split("│")[1:-1]] for line in table.splitlines()]
    advice = {row[0]: row[-1] for row in cells if row and row[0] in ("200", "400")}
    assert set(advice) == {"200", "400"}
    assert set(advice.values()) <= {"medob", "kalman"}
    text = stage.read_text(encoding="utf-8")
    assert "[calibration]" in text
    assert "[calibration.lag]" in text
    read = read_stage_file(stage)
    assert read.calibration["band"] == pytest.approx((140.0, 600.0))
    assert read.calibration["force_free_error"] <= read.calibration["identified_error"]
    medob = read.observer_stage("medob")
    assert medob is read.calibrated
    assert read.calibrated.motor_dead_time == pytest.approx(
        tomllib.loads(text)["calibration"]["lag"]["motor_dead_time"])
    assert read.observer_stage("kalman").motor_dead_time == read.stage.motor_dead_time
    # the stage file without the tooth pass has no calibration: MEDOB takes the identified one
    plain = read_stage_file(chain.stage)
    assert plain.calibrated is None
    assert plain.observer_stage("medob") == plain.observer_stage()
    # cutforce friction and estimate both take MEDOB's calibrated stage: the map fits
    fmap = tmp_path / "friction.parquet"
    built = invoke("friction", *chain.idle, "--machine", chain.machine, "--stage", stage,
                   "-o", fmap)
    assert built.exit_code == 0, built.stderr
    assert load_friction(fmap).provenance.stage_fingerprint == stage_fingerprint(medob)
    result = invoke("estimate", chain.cut_files[0], "--machine", chain.machine, "--stage", stage,
                    "--friction", fmap, "-o", tmp_path / "force.parquet")
    assert result.exit_code == 0, result.stderr
    assert "other stage parameters" not in result.stderr


def test_estimate_kalman_warns_where_the_identification_doubted_its_chain(chain, tmp_path):
    text = chain.stage.read_text(encoding="utf-8")
    doubt = ('"[undetermined-split] table_mass = 6.1 ± 38: the sweep does not determine it",'
             ' "[undetermined-lag] extra lag τ = 181 ± 120 µs: the sweep does not determine it"')
    assert "[undetermined-split]" not in text
    if "warnings = [" in text:
        doubted = text.replace("warnings = [", f"warnings = [{doubt}, ", 1)
    else:
        doubted = text.replace("[identification]\n", f"[identification]\nwarnings = [{doubt}]\n", 1)
    stage = tmp_path / "doubted.toml"
    stage.write_text(doubted, encoding="utf-8")
    args = ["estimate", chain.cut_files[0], "--machine", chain.machine, "--stage", stage]
    kalman = invoke(*args, "--method", "kalman", "-o", tmp_path / "k.parquet")
    assert kalman.exit_code == 0, kalman.stderr
    assert "warning:" in kalman.stderr
    assert "[undetermined-split]" in kalman.stderr
    assert "[undetermined-lag]" in kalman.stderr
    assert "consider --method medob" in kalman.stderr
    assert "--method medob" in kalman.stderr
    medob = invoke(*args, "-o", tmp_path / "m.parquet")
    assert medob.exit_code == 0, medob.stderr
    assert "undetermined-split" not in medob.stderr


def test_estimate_without_reference_or_friction(chain, tmp_path):
    columns = export_columns(chain.cuts[0])
    del columns["fx_N"]
    plain = write_export(tmp_path / "plain.csv", columns)
    out = tmp_path / "plain-force.csv"
    result = invoke("estimate", plain, "--machine", chain.no_reference, "--stage", chain.stage,
                    "-o", out)
    assert result.exit_code == 0, result.stderr
    assert "no --friction map" in result.stderr
    assert "no reference" in result.output
    assert list(estimation.load_estimate(out).columns) == ["time", "force", "valid"]
    # the machine file maps a reference the file lacks: refused, naming the column
    missing = invoke(*estimate_args(chain, plain), "-o", tmp_path / "x.csv")
    assert_one_error(missing, "plain.csv", "'fx_N' of signals.force not found")


def test_estimate_several_inputs_into_a_folder(chain, tmp_path):
    folder = tmp_path / "forces"
    result = invoke(*estimate_args(chain, *chain.cut_files), "--serial", "--format", "csv",
                    "-o", folder)
    assert result.exit_code == 0, result.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["cut1.force.csv", "cut2.force.csv"]
    single = tmp_path / "single.csv"
    assert invoke(*estimate_args(chain, chain.cut_files[1]), "-o", single).exit_code == 0
    assert (folder / "cut2.force.csv").read_bytes() == single.read_bytes()
    for path in chain.cut_files:
        assert path.name in result.output


def test_estimate_folder_reports_a_bad_input_and_writes_the_others(chain, tmp_path):
    bad = write_export(tmp_path / "bad.csv", export_columns(chain.cuts[0]),
                       {("iq_mA", 500): ""})
    folder = tmp_path / "forces"
    result = invoke(*estimate_args(chain, chain.cut_files[0], bad, chain.cut_files[1]),
                    "--serial", "-o", folder)
    assert_one_error(result, "bad.csv", "empty cell in column 'iq_mA' at " + row_of(500))
    assert sorted(p.name for p in folder.iterdir()) == ["cut1.force.parquet",
                                                         "cut2.force.parquet"]
    assert "cut1.csv" in result.output


def test_estimate_warns_about_another_feed_speed(chain, tmp_path):
    # the same stroke at 4 mm/s (the end of the trace, a retract, must be in the map)
    slow = simulate(chain.cfg, "cut", spindle_speed=4000.0, run=6, seed=5, duration=0.35)
    path = write_export(tmp_path / "slow.csv", export_columns(slow))
    result = invoke(*estimate_args(chain, path), "-o", tmp_path / "slow-force.csv")
    assert result.exit_code == 0, result.stderr
    assert result.stderr.startswith("warning: ")
    assert "the table moves at 4 mm/s" in result.stderr
    assert "friction map was made at 7 mm/s" in result.stderr


def test_idle_runs_must_be_sampled_alike():
    def ramp(period: float) -> Trace:
        t = np.arange(2000) * period
        return Trace(time=t, current=np.zeros(t.size), motor_angle=t * 10.0,
                     table_position=0.01 + t * 5e-3,
                     meta=TraceMeta(sample_period=period, source=f"ramp{period * 1e6:g}.csv"))

    motion = estimation.check_idle_trajectory([ramp(50e-6), ramp(50e-6)])
    assert motion[0].feed_speed == pytest.approx(5e-3, rel=0.01)
    assert list(motion[0].ranges) == [1]
    with pytest.raises(ValueError, match=r"sampled at different periods: ramp50\.csv 50 µs"):
        estimation.check_idle_trajectory([ramp(50e-6), ramp(100e-6)])


def test_estimate_usage_errors(chain, tmp_path):
    two = invoke(*estimate_args(chain, *chain.cut_files), "-o", tmp_path / "x.csv")
    assert two.exit_code == 2
    assert "2 inputs need a folder" in two.stderr
    both = invoke(*estimate_args(chain, chain.cut_files[0]), "--serial", "--scheduler",
                  "tcp://127.0.0.1:1", "-o", tmp_path / "x.csv")
    assert both.exit_code == 2
    assert "exclude each other" in both.stderr
    same = invoke(*estimate_args(chain, chain.cut_files[0], chain.cut_files[0]),
                  "-o", tmp_path / "f")
    assert_one_error(same, "would both write")
    assert list(tmp_path.iterdir()) == []


# -- bad inputs through estimate ------------------------------------------------------------------

Edit = Callable[[dict[str, np.ndarray]], tuple[dict[str, np.ndarray], dict]]


def _drop(name: str) -> Edit:
    return lambda c: ({k: v for k, v in c.items() if k != name}, {})


def _rename(old: str, new: str) -> Edit:
    return lambda c: ({(new if k == old else k): v for k, v in c.items()}, {})


def _cell(name: str, i: int, text: str) -> Edit:
    return lambda c: (c, {(name, i): text})


def _change(name: str, f: Callable[[np.ndarray], np.ndarray]) -> Edit:
    return lambda c: ({**c, name: f(c[name].copy())}, {})


def _set(i: int, value: float) -> Callable[[np.ndarray], np.ndarray]:
    def edit(x: np.ndarray) -> np.ndarray:
        x[i] = value
        return x

    return edit


BAD_EXPORTS: dict[str, tuple[Edit, list[str]]] = {
    "missing column": (_drop("lin_nm"), [
        "column 'lin_nm' of signals.table_position not found",
        "present: 't_us', 'iq_mA', 'enc_cnt', 'fx_N'"]),
    "misnamed column": (_rename("iq_mA", "IQ_mA"), [
        "column 'iq_mA' of signals.current not found (did you mean 'IQ_mA'?)"]),
    "nan cell": (_cell("iq_mA", 100, "nan"), ["NaN in column 'iq_mA' at " + row_of(100)]),
    "empty cell": (_cell("enc_cnt", 50, ""), ["empty cell in column 'enc_cnt' at " + row_of(50)]),
    "text cell": (_cell("fx_N", 70, "n/a"), ["'n/a' is not a number (column 'fx_N', "
                                              + row_of(70)]),
    "time backwards": (_change("t_us", _set(1000, 49_900)), [
        "time (column 't_us') does not increase at " + row_of(1000)]),
    "irregular time": (_change("t_us", _set(1000, 50_020)), [
        "irregular time step at " + row_of(1000)]),
    "gap": (lambda c: ({k: np.delete(v, np.s_[1000:1010]) for k, v in c.items()}, {}), [
        "gap in time (column 't_us') before " + row_of(1000), "10 sample(s) missing"]),
    "sample period": (lambda c: ({k: v[::2] for k, v in c.items()}, {}), [
        "sampled every 100 µs (column 't_us') but signals.sample_period is 50 µs"]),
    "current in nA": (_change("iq_mA", lambda x: x * 1e6), [  # mapped as mA
        "exceeds 1000 A", "column 'iq_mA'", "check signals.current.scale"]),
    "position jump": (_change("lin_nm", lambda x: x + np.where(np.arange(x.size) >= 2000,
                                                               3_000_000_000, 0)), [
        "more than a plausible stroke of 2 m", "column 'lin_nm'", row_of(2000)]),
    "outside the friction map": (_change("lin_nm", lambda x: x + 50_000_000), [
        "friction map does not cover the trace", "moving towards +x the trace needs [60."]),
    "other direction": (lambda c: ({k: (v if k == "t_us" else v[::-1]) for k, v in c.items()},
                                   {}), ["friction map does not cover the trace",
                                         "moving towards -x"]),
}


@pytest.mark.parametrize("case", list(BAD_EXPORTS))
def test_estimate_refuses_bad_exports(chain, tmp_path, case):
    edit, fragments = BAD_EXPORTS[case]
    columns, cells = edit(export_columns(chain.cuts[0]))
    bad = write_export(tmp_path / "bad.csv", columns, cells)
    out = tmp_path / "out.parquet"
    assert_one_error(invoke(*estimate_args(chain, bad), "-o", out), "bad.csv:", *fragments)
    assert list(tmp_path.iterdir()) == [bad]


def test_estimate_refuses_unreadable_files_and_bad_settings(chain, tmp_path):
    png = tmp_path / "scope.csv"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
    blob = tmp_path / "blob.dat"
    blob.write_bytes(bytes(range(256)) * 4)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    (tmp_path / "folder.csv").mkdir()
    out = tmp_path / "out" / "f.parquet"
    (tmp_path / "out").mkdir()
    cut = chain.cut_files[0]
    for args, fragments in [
        ([png], ["scope.csv: this is a PNG image, not a trace file"]),
        ([blob], ["blob.dat: binary file of unknown type"]),
        ([empty], ["empty.csv: the file is empty"]),
        ([tmp_path / "folder.csv"], ["folder.csv: not a regular file"]),
        ([tmp_path / "none.csv"], ["none.csv: no such file"]),
    ]:
        assert_one_error(invoke(*estimate_args(chain, *args), "-o", out), *fragments)
    stage_args = ["estimate", cut, "--stage", chain.stage, "-o", out]
    assert_one_error(invoke(*stage_args, "--machine", chain.other),
                     str(chain.stage), "catalog.torque_constant = 0.4 disagrees",
                     "identify the stage again")
    assert_one_error(invoke(*stage_args, "--machine", chain.machine, "--friction", cut),
                     str(cut), "cannot read friction map")
    assert_one_error(invoke(*stage_args, "--machine", chain.machine, "--friction",
                            tmp_path / "none.parquet"), "none.parquet: friction map not found")
    assert_one_error(invoke("estimate", cut, "--machine", chain.machine, "--stage", cut,
                            "-o", out), str(cut), "invalid TOML")
    assert_one_error(invoke(*estimate_args(chain, cut), "-o", tmp_path / "nodir" / "f.csv"),
                     "does not exist")
    assert list((tmp_path / "out").iterdir()) == []


def test_score_and_output_paths_edge_cases(tmp_path):
    mask = np.array([0, 1, 1, 0, 1, 1, 1, 0], dtype=bool)
    assert longest_run(mask) == (4, 7)
    assert longest_run(np.zeros(3, dtype=bool)) is None
    paths, folder = estimation.output_paths([Path("a/cut.csv")], tmp_path / "cut.parquet")
    assert paths == [tmp_path / "cut.parquet"]
    assert not folder
    paths, folder = estimation.output_paths([Path("a/x.csv"), Path("b/y.tdms")], tmp_path, "csv")
    assert paths == [tmp_path / "x.force.csv", tmp_path / "y.force.csv"]
    assert folder
    with pytest.raises(ValueError, match="overwrite its input"):
        estimation.output_paths([tmp_path / "x.csv"], tmp_path / "x.csv")
    # a typo'd suffix is no folder to create; an existing folder of that name is one
    with pytest.raises(ValueError, match=r"force\.txt: an estimate file must end in \.csv or"):
        estimation.output_paths([Path("a/cut.csv")], tmp_path / "force.txt")
    (tmp_path / "run.v2").mkdir()
    paths, folder = estimation.output_paths([Path("a/cut.csv")], tmp_path / "run.v2")
    assert (paths, folder) == ([tmp_path / "run.v2" / "cut.force.parquet"], True)
    trace = Trace(time=np.arange(5) * 1e-3, current=np.zeros(5), motor_angle=np.zeros(5),
                  table_position=np.zeros(5), meta=TraceMeta(sample_period=1e-3))
    with pytest.raises(ValueError, match="does not move"):
        estimation.feed_motion(trace)


def test_estimate_refuses_a_trace_without_any_valid_sample(tmp_path):
    # a few samples are shorter than the observer's start-up: nothing valid to write
    trace = simulate("paper2016", "cut", spindle_speed=7000, duration=0.05, seed=3).slice(0, 5)
    src = save_trace(trace.without_truth(), tmp_path / "short.parquet")
    machine = tmp_path / "machine.toml"
    machine.write_text(
        '[drive]\ntorque_constant = 0.40\nscrew_lead = 0.005\ncurrent_loop_bandwidth = 4000.0\n'
    )
    stage = tmp_path / "stage.toml"
    save_stage(
        identify(simulate("paper2016", "sweep", seed=1, duration=3.0).without_truth(),
                 load_machine(machine)),
        stage,
    )
    out = tmp_path / "force.csv"
    result = CliRunner().invoke(cli.main, ["estimate", str(src), "--machine", str(machine),
                                           "--stage", str(stage), "-o", str(out)])
    assert result.exit_code == 1, result.output
    assert "no valid estimate in 5 samples" in result.stderr
    assert not out.exists()
