#!/usr/bin/env bash
# MEDOB through the command line on a simulated stage, without and with `cutforce identify
# --tooth-pass` (docs/calibration.md): the same sweep, idling runs and cut, scored against
# the simulator's true force (error std below 1.5 x the tooth pass, within 400-1000 Hz).
#
#   bash docs/cli_calibration.sh PRESET SPINDLE_SPEED [FOLDER]
#
# The tooth-pass frequencies given to identify are the preset's own spindle speeds times its
# flutes / 60 (a stage-family member: 0.35, 0.8, 1.0 and 1.4 x its first resonance).
set -euo pipefail
preset=$1; speed=$2; dir=${3:-cli-calibration-$preset}
mkdir -p "$dir"; cd "$dir"
python - "$preset" <<'PY'
import sys
from cutforce.demo import _machine_toml
from cutforce.simulation import catalog_machine, load_preset
cfg = load_preset(sys.argv[1])
with open("machine.toml", "w") as f:
    f.write(_machine_toml(catalog_machine(cfg), cfg.name))
with open("tooth-pass.txt", "w") as f:
    f.write(",".join(f"{s / 60 * cfg.cutting.flutes:.1f}" for s in cfg.cutting.spindle_speeds))
PY
cutforce simulate --preset "$preset" --scenario sweep -o sweep.parquet > /dev/null
cutforce identify sweep.parquet --machine machine.toml -o plain.toml > /dev/null 2>&1
cutforce identify sweep.parquet --machine machine.toml -o calibrated.toml \
    --tooth-pass "$(cat tooth-pass.txt)" 2> /dev/null | grep -A3 "^calibration" || true
idle=()
for k in 1 2 3 4 5; do
    cutforce simulate --preset "$preset" --scenario idle --spindle-speed "$speed" --run $k \
        --seed $((10 + k)) --duration 0.4 -o idle$k.parquet > /dev/null
    idle+=(idle$k.parquet)
done
cutforce simulate --preset "$preset" --scenario cut --spindle-speed "$speed" --run 6 --seed 16 \
    --duration 0.4 -o cut.parquet > /dev/null
for stage in plain calibrated; do
    cutforce friction "${idle[@]}" --machine machine.toml --stage $stage.toml --method medob \
        -o friction-$stage.parquet > /dev/null 2>&1
    cutforce estimate cut.parquet --machine machine.toml --stage $stage.toml \
        --friction friction-$stage.parquet --method medob -o force-$stage.parquet &> /dev/null
done
python - "$preset" "$speed" <<'PY'
import dataclasses
import sys

import numpy as np

from cutforce.estimation import load_estimate
from cutforce.estimation.calibration import band_cutoff
from cutforce.evaluation import error_std
from cutforce.io import load_trace
from cutforce.simulation import load_preset

cfg = load_preset(sys.argv[1])
cutoff = band_cutoff(float(sys.argv[2]) / 60 * cfg.cutting.flutes)
cut = load_trace("cut.parquet")  # the simulated truth, read here for the score only
for stage in ("plain", "calibrated"):
    est = load_estimate(f"force-{stage}.parquet").to_estimate()
    est = dataclasses.replace(est, force_measured=np.interp(est.time, cut.time, cut.force_true))
    error = error_std(est, tuple(cut.meta.extra["cut_window"]), cutoff=cutoff)
    print(f"{sys.argv[1]} {sys.argv[2]} min^-1, MEDOB with the {stage} stage file:"
          f" error std {error:.2f} N")
PY
