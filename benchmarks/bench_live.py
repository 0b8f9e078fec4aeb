"""The live view's targets: latency, update rate, CPU share, zero samples dropped at 1x.

Runs ``cutforce live`` on a replayed simulated 20 kHz cut (the live demo's files, made with
``--duration`` s of full engagement; Kalman observer, the tool monitors on, a flute breaking
half-way) at real time (1x), as a user starts it, in a
subprocess, with a headless Chromium (the OS package, through Playwright) watching the page:

* sample-to-screen latency: measured by the page for every update it draws (time stamps
  carried from the sample's entry into the command to the page, clocks synced by pings);
  median and 95th percentile;
* updates per second: drawn by the page, median of its per-second counts;
* CPU: the command's process (estimator, monitors, web server, archive), user + system time
  per wall second over the steady part, median of 5 s windows, in % of one core;
* samples dropped: rows of the archive against samples of the file (must be 0).

Baselines in the same run: the same command with no browser (pipeline without the web
side), and the batch estimate of the same trace (``estimate_force``), as CPU per second of
signal. Usage::

    python benchmarks/bench_live.py [--duration 60] [--passes 1] [--no-browser-baseline]
    python benchmarks/bench_live.py --passes 10 --no-browser-baseline  # a 10-minute replay
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

CHROMIUM = os.environ.get("CUTFORCE_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def start(files, folder: Path) -> tuple[subprocess.Popen, str, list[str]]:
    cmd = [sys.executable, "-m", "cutforce", "live", "--machine", str(files.machine),
           "--stage", str(files.stage), "--friction", str(files.friction),
           "--method", files.method, "--spindle-speed", str(files.spindle_speed),
           "--flutes", str(files.flutes), "--source", f"replay:{files.cut}", "--port", "0",
           "--archive", str(folder), "--events", str(folder / "events.jsonl"), "--exit-at-end"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []

    def read():
        for line in proc.stdout:
            lines.append(line.rstrip())

    threading.Thread(target=read, daemon=True).start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        url = next((x.split("live view on ")[1].split()[0] for x in lines if "live view on" in x),
                   None)
        if url:
            return proc, url, lines
        if proc.poll() is not None:
            raise SystemExit("\n".join(lines))
        time.sleep(0.05)
    raise SystemExit("no address from cutforce live")


def cpu_windows(pid: int, proc: subprocess.Popen, skip: float, window: float = 5.0,
                page=None) -> list[float]:
    """CPU share of one core per window until the process ends (the first ``skip`` s left out)."""
    time.sleep(skip)
    shares = []
    c0, t0 = cpu_seconds(pid), time.monotonic()
    while proc.poll() is None:
        end = time.monotonic() + window
        while time.monotonic() < end and proc.poll() is None:
            if page is not None:
                page.wait_for_timeout(200)
            else:
                time.sleep(0.2)
        try:
            c1, t1 = cpu_seconds(pid), time.monotonic()
        except FileNotFoundError:
            break
        if t1 - t0 >= 0.8 * window and proc.poll() is None:
            shares.append((c1 - c0) / (t1 - t0))
        c0, t0 = c1, t1
    return shares


def run_live(files, browser: bool) -> dict:
    from cutforce.live import latest_run, read_archive

    with tempfile.TemporaryDirectory() as d:
        proc, url, _ = start(files, Path(d))
        result: dict = {}
        if browser:
            from playwright.sync_api import sync_playwright

            with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
                ctx = p.chromium.launch_persistent_context(
                    profile, executable_path=CHROMIUM, headless=True, args=ARGS,
                    viewport={"width": 1600, "height": 900})
                page = ctx.new_page()
                page.goto(url)
                rates: list[int] = []
                shares = []
                # CPU windows while sampling the page's per-second update count
                c0, t0 = cpu_seconds(proc.pid), time.monotonic()
                start_at = t0 + 5.0  # start-up (numba load, page load) left out
                last = time.monotonic()
                lat: list[float] = []
                while proc.poll() is None:
                    page.wait_for_timeout(1000)
                    if proc.poll() is not None:
                        break
                    now = time.monotonic()
                    try:
                        rates.append(page.evaluate("window.cutforce.rate"))
                        lat = page.evaluate("window.cutforce.latencies")
                    except Exception:
                        break
                    if now >= start_at and now - last >= 5.0:
                        try:
                            c1 = cpu_seconds(proc.pid)
                        except FileNotFoundError:
                            break
                        if t0 >= start_at - 5.0 and now - t0 > 0:
                            shares.append((c1 - c0) / (now - t0))
                        c0, t0, last = c1, now, now
                ctx.close()
            steady = rates[5:-1] or rates
            result.update(latency_p50=_q(lat, 0.5), latency_p95=_q(lat, 0.95), frames=len(lat),
                          updates_median=statistics.median(steady) if steady else None,
                          cpu_median=statistics.median(shares[1:] or shares) if shares else None,
                          cpu_windows=len(shares))
        else:
            shares = cpu_windows(proc.pid, proc, skip=5.0)
            result.update(cpu_median=statistics.median(shares) if shares else None,
                          cpu_windows=len(shares))
        code = proc.wait(60)
        run = read_archive(latest_run(Path(d)))
        events = [json.loads(x) for x in (Path(d) / "events.jsonl").read_text().splitlines()]
        result.update(exit=code, archived=run.estimate.num_rows,
                      events=[(e["kind"], round(e["time"], 4)) for e in events])
        return result


def _q(values: list[float], q: float) -> float | None:
    if not values:
        return None
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0,
                        help="s of cutting replayed (per pass)")
    parser.add_argument("--passes", type=int, default=1,
                        help="passes back and forth (1: one pass in which a flute breaks)")
    parser.add_argument("--folder", type=Path, default=Path("bench-live-files"))
    parser.add_argument("--no-browser-baseline", action="store_true")
    args = parser.parse_args()

    from cutforce.estimation import EstimatorSettings, estimate_force
    from cutforce.friction import load_friction
    from cutforce.identification.stage_file import load_stage
    from cutforce.io import load_trace
    from cutforce.live_demo import prepare_live_demo
    from cutforce.machine import load_machine

    files, _ = prepare_live_demo(args.folder / f"{args.duration:g}s-x{args.passes}",
                                 duration=args.duration, passes=args.passes)
    trace = load_trace(files.cut)
    machine = load_machine(files.machine)
    stage, fmap = load_stage(files.stage, machine), load_friction(files.friction)
    settings = EstimatorSettings.for_machine(machine, files.method)
    times = []
    for _ in range(3):
        t0 = time.process_time()
        estimate_force(trace, stage, fmap, settings)
        times.append(time.process_time() - t0)
    batch = statistics.median(times) / trace.duration
    print(f"trace: {len(trace)} samples at {1 / trace.sample_period:g} Hz,"
          f" {trace.duration:.1f} s (live demo files, {files.spindle_speed:g} min^-1)")
    print(f"baseline: batch estimate_force: {100 * batch:.2f} % of one core per second of"
          " signal (median of 3)")
    if not args.no_browser_baseline:
        alone = run_live(files, browser=False)
        print("baseline: cutforce live, no browser:"
              f" CPU {100 * alone['cpu_median']:.1f} % of one core (median of"
              f" {alone['cpu_windows']} 5 s windows), archived {alone['archived']} of"
              f" {len(trace)} samples, exit {alone['exit']}")
    full = run_live(files, browser=True)
    print("cutforce live with a headless Chromium on the page:")
    print(f"  sample-to-screen latency: median {1e3 * full['latency_p50']:.0f} ms,"
          f" 95th percentile {1e3 * full['latency_p95']:.0f} ms ({full['frames']} updates)"
          "   target <= 200 ms")
    print(f"  updates per second: median {full['updates_median']}   target >= 20")
    print(f"  CPU of the command: {100 * full['cpu_median']:.1f} % of one core (median of"
          f" {full['cpu_windows']} 5 s windows)   target <= 50 %")
    dropped = len(trace) - full["archived"]
    print(f"  samples dropped: {dropped} (archived {full['archived']} of {len(trace)}),"
          f" exit {full['exit']}   target 0")
    print(f"  monitor events: {full['events']}"
          + (f" (a flute breaks at {files.breakage_time:.4f} s)" if files.passes == 1 else ""))
    print(json.dumps({"batch_cpu": batch, **full}))


if __name__ == "__main__":
    main()
