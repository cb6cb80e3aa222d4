"""The ``gcs`` command line: argument parsing and exit codes only.

Exit status: 0 success; 2 bad input (one message, no traceback); 130 interrupted; 1 anything else.
"""

from __future__ import annotations

import os

# The control loop multiplies tiny matrices: BLAS worker threads only steal the second core from
# rerun's writer and from the loop itself. Set before numpy is first imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from gcs import __version__
from gcs.config import ConfigError

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own exit 2, with our one-line shape
        self.print_usage(sys.stderr)
        print(f"gcs: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive: {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gcs", description="Fly a UAV fleet over a moving flood with a USV as its charging base.")
    parser.add_argument("--version", action="version", version=f"gcs {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_run_and_sim(sub)
    _add_records(sub)
    _add_studies(sub)
    _add_bench(sub)
    return parser


def _add_run_and_sim(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser("run", help="fly a fleet file (on the kinematic mock with --mock)")
    run.add_argument("--fleet", required=True, type=Path, help="the fleet file (YAML)")
    run.add_argument("--mock", action="store_true", help="use the built-in kinematic mock instead of MAVLink endpoints")
    run.add_argument("--duration", type=_positive_float, help="seconds to run (default: run.duration)")
    run.add_argument("--rrd", type=Path, help="rerun recording to write (default: runs/<time>-<mode>-<controller>.rrd)")
    run.add_argument("--summary", type=Path, help="write the run summary JSON here")
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a fleet-file value by dotted path; VALUE is YAML (repeatable)",
    )
    run.add_argument("--seed", type=int, help="seed of the random draws (overrides run.seed)")
    run.add_argument("--quiet", action="store_true", help="print only the summary at the end")
    run.add_argument(
        "--viewer", action="store_true", help="also show the run live in the rerun viewer (needs a display)"
    )

    sim = sub.add_parser("sim", help="serve FILE's MAVLink endpoints with mock vehicles, until Ctrl-C")
    sim.add_argument("--fleet", required=True, type=Path, help="the fleet file whose endpoints to serve")
    sim.add_argument("--fast", action="store_true", help="skip the long waits of a fresh autopilot (EKF, GPS)")
    sim.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    sim.add_argument("--quiet", action="store_true", help="print nothing but errors")
    sim.add_argument(
        "--faults", type=Path, metavar="FILE", help="faults to inject (a sim.faults section of its own; replaces it)"
    )


def _add_records(sub: argparse._SubParsersAction) -> None:
    inspect = sub.add_parser("inspect", help="metrics of a finished run, from its recording alone")
    inspect.add_argument("rrd", type=Path, help="the run's .rrd recording")
    inspect.add_argument("--json", action="store_true", help="print the summary as JSON")

    plot = sub.add_parser("plot", help="figures of a run from its recording: the paper's Fig. 3, or errors")
    plot.add_argument("recording", type=Path, metavar="RUN.rrd")
    plot.add_argument("--out", type=Path, help="the PNG to write (default: RUN.png, or RUN-errors.png)")
    plot.add_argument("--kind", choices=["map", "errors"], default="map", help="map: six panels; errors: curves")
    plot.add_argument("--at", help="map: the times of the panels, e.g. 0,30,31,60,61,100 (default: key moments)")
    plot.add_argument("--vs", type=Path, metavar="OTHER.rrd", help="errors: overlay a second run")


def _add_studies(sub: argparse._SubParsersAction) -> None:
    sweep = sub.add_parser(
        "sweep",
        help="many mock runs over a grid of fleet-file values, on Dask; `gcs sweep report RESULTS` (docs/sweeps.md)",
    )
    sweep.add_argument("file", type=Path, help="the sweep file (YAML: base, set, seeds, axes, out), or `report`")
    sweep.add_argument("results", nargs="?", type=Path, help="with `report`: the results file (Parquet)")
    sweep.add_argument("--out", type=Path, help="with `report`: where the tables and PNGs go (default RESULTS-report/)")
    sweep.add_argument(
        "--figure", action="append", default=[], help="with `report`: a summary figure to report (repeatable)"
    )
    sweep.add_argument("--workers", type=int, help="worker processes of the local cluster (default: the cores)")
    sweep.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:8786, instead of a local cluster")
    sweep.add_argument("--retry-failed", action="store_true", help="run again the runs whose rows hold an error")

    tune = sub.add_parser("tune", help="an Optuna study over a controller's gains, its trials on Dask (docs/sweeps.md)")
    tune.add_argument("file", type=Path, help="the tune file (YAML: base, set, params, objective, seeds, held_out)")
    tune.add_argument("--trials", type=int, help="trials in the study, those already run included (default: trials:)")
    tune.add_argument("--workers", type=int, help="worker processes of the local cluster (default: the cores)")
    tune.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:8786, instead of a local cluster")


def _add_bench(sub: argparse._SubParsersAction) -> None:
    bench = sub.add_parser("bench", help="benchmarks (see docs/performance.md)")
    bench_sub = bench.add_subparsers(dest="bench", required=True, parser_class=_Parser)
    scenario = bench_sub.add_parser("run", help="wall time of whole mock runs, with and without a recording")
    scenario.add_argument("--fleet", type=Path, default=Path("fleet.yaml"))
    scenario.add_argument("--repeat", type=int, default=3, help="runs to time (the median is reported)")
    scenario.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    scenario.add_argument("--json", type=Path, help="write the results here as JSON")
    scenario.add_argument(
        "--baseline", metavar="REV", help="also time this git revision's code, alternated with this checkout's"
    )
    mav = bench_sub.add_parser("mavlink", help="how many MAVLink mock vehicles one gcs serves in time")
    mav.add_argument("--vehicles", default="25,50,100,150,200,250", help="fleet sizes to try (comma separated)")
    mav.add_argument("--rate", type=_positive_float, default=20.0, help="control and telemetry rate, Hz")
    mav.add_argument("--duration", type=_positive_float, default=20.0, help="seconds flown per size")
    mav.add_argument("--per-endpoint", type=int, default=25, help="vehicles sharing each UDP endpoint")
    mav.add_argument("--json", type=Path, help="write the results here as JSON")
    fit = bench_sub.add_parser("profile", help="a vehicle profile against its real SITL measurements")
    fit.add_argument("--vehicle", default="arducopter", help="the profile (ideal, arducopter, px4)")
    fit.add_argument("--plot", type=Path, help="write the figures here (PNG; the loop's beside it, -loop.png)")
    fit.add_argument("--json", type=Path, help="write the figures here as JSON")
    ctl = bench_sub.add_parser("controller", help="model_based against FATII and proportional on vehicles that lag")
    ctl.add_argument("--vehicle", default="arducopter", help="the profile of the step and the gusts")
    ctl.add_argument("--gains", default="0.5,0.75,1,1.25,1.5,2,2.5,3", help="the proportional sweep's gains")
    ctl.add_argument("--workers", type=int, help="runs at once (default: one per core)")
    ctl.add_argument("--plot", type=Path, help="write the figure here (PNG)")
    ctl.add_argument("--json", type=Path, help="write the figures here as JSON")
    soak = bench_sub.add_parser("soak", help="hours of the endurance watch on the mock, its memory sampled")
    soak.add_argument("--fleet", type=Path, default=Path("examples/fleet-endurance.yaml"))
    soak.add_argument("--hours", type=_positive_float, default=2.0, help="hours of mission")
    soak.add_argument("--every", type=_positive_float, default=300.0, help="RSS sampled every this many s of mission")
    soak.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    soak.add_argument("--json", type=Path, help="write the samples here as JSON")
    bsw = bench_sub.add_parser("sweep", help="runs per minute on Dask with 1, 2, all cores, against one process")
    bsw.add_argument("--fleet", type=Path, help="the fleet file of every run (default: fleet.yaml)")
    bsw.add_argument("--runs", type=int, default=16, help="how many runs (seeds 0..N-1)")
    bsw.add_argument("--duration", type=_positive_float, default=20.0, help="seconds of mission per run")
    bsw.add_argument("--cores", help="worker counts to try, comma separated (default: 1, 2 and all)")
    bsw.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    bsw.add_argument("--json", type=Path, help="write the results here as JSON")
    cov = bench_sub.add_parser("coverage", help="the coverage engine's speed and accuracy, n = 8 to 2048")
    cov.add_argument("--n", default="8,32,128,512,2048", help="fleet sizes (comma separated)")
    cov.add_argument("--polygon", help="'square', a file (GeoJSON or a list of [x, y], metres) or an inline list")
    cov.add_argument("--sigma", default="30", help="sigma of the Gaussian, m: one number or sx,sy")
    cov.add_argument("--mean", help="mean of the Gaussian x,y in m (default: the region's centroid)")
    cov.add_argument("--seed", type=int, default=0, help="seed of the points")
    cov.add_argument("--json", type=Path, help="write the results here as JSON")
    real = bench_sub.add_parser(
        "sitl", help="fleet files on real ArduCopter, PX4 SIH and ArduRover SITL, beside their --mock predictions"
    )
    real.add_argument("--flight", action="append", default=[], help="only this flight (repeatable; default: all)")
    real.add_argument("--json", type=Path, help="write the results here as JSON")
    real.add_argument("--keep", type=Path, help="keep each flight's autopilot folders, logs and recordings here")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from gcs.study.sweep import run_sweep

    if str(args.file) == "report":
        from gcs.study.report import DEFAULT_FIGURES, report

        if args.results is None:
            raise ConfigError("gcs sweep report", None, "which results file? gcs sweep report RESULTS.parquet")
        text, written = report(args.results, args.out, tuple(args.figure) or DEFAULT_FIGURES)
        print(text)
        for path in written:
            print(f"wrote {path}")
        return EXIT_OK
    if args.results is not None:
        raise ConfigError("gcs sweep", None, f"one sweep file, not two: {args.file} {args.results}")

    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", None, f"must be at least 1, got {args.workers}")
    result = run_sweep(args.file, workers=args.workers, scheduler=args.scheduler, retry_failed=args.retry_failed)
    print(
        f"{result.ran} runs done ({result.failed} failed), {result.skipped} already in {result.out}",
        flush=True,
    )
    return EXIT_FAILURE if result.failed else EXIT_OK


def _cmd_tune(args: argparse.Namespace) -> int:
    from gcs.study.tune import run_tune

    for option, value in (("--trials", args.trials), ("--workers", args.workers)):
        if value is not None and value < 1:
            raise ConfigError(option, None, f"must be at least 1, got {value}")
    result = run_tune(args.file, trials=args.trials, workers=args.workers, scheduler=args.scheduler)
    held = f"{result.held_out:.4g}" if result.held_out is not None else "none"
    base = f"{result.held_out_base:.4g}" if result.held_out_base is not None else "none"
    same = f"{result.reference_value:.4g}" if result.reference_value is not None else "none"
    print(
        f"best {result.best} = {result.best_value:.4g} (the reference: {same}); on the held-out floods {held}"
        f" (the reference: {base})"
    )
    print(f"wrote {result.out}")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from gcs.config import check_run_length, load_fleet
    from gcs.record.summary import format_summary
    from gcs.run import RunOptions, run_fleet

    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"run.seed={args.seed}")
    config = load_fleet(args.fleet, overrides)
    if args.duration is not None:  # the run's length is bounded as run.duration is
        check_run_length(config, args.duration, f"{args.fleet} (--duration {args.duration:g})")
    options = RunOptions(
        mock=args.mock,
        duration=args.duration,
        rrd=args.rrd,
        summary=args.summary,
        quiet=args.quiet,
        viewer=args.viewer,
        source=str(args.fleet),
    )
    summary, status = run_fleet(config, options)  # a fleet that never got ready: status 1, said
    print(format_summary(summary), flush=True)
    return status


def _cmd_sim(args: argparse.Namespace) -> int:
    import signal

    from gcs.config import load_fleet
    from gcs.run.serve import serve_fleet
    from sim_backend.faults import load_faults

    config = load_fleet(args.fleet, args.overrides)
    try:
        faults = load_faults(args.faults) if args.faults is not None else config.sim.faults
    except ValueError as exc:
        raise ConfigError("--faults", None, str(exc)) from None
    stopping = {"now": False}

    def stop(signum: int, frame: object) -> None:
        stopping["now"] = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)

    def report(line: str) -> None:
        if not args.quiet:
            print(f"gcs sim: {line}", flush=True)

    try:
        serve_fleet(config, fast=args.fast, stop=lambda: stopping["now"], report=report, faults=faults)
    except ValueError as exc:  # faults naming what the fleet file does not have
        print(f"gcs: error: {args.fleet}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"gcs: error: {args.fleet}: cannot serve the endpoints: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    report("stopped")
    return EXIT_OK


def _cmd_inspect(args: argparse.Namespace) -> int:
    from gcs.record.inspect import inspect_recording
    from gcs.record.reader import RecordingError
    from gcs.record.summary import format_summary

    try:
        summary = inspect_recording(args.rrd)
    except RecordingError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return EXIT_OK


def _cmd_plot(args: argparse.Namespace) -> int:
    from gcs.record.plot import plot_errors, plot_map
    from gcs.record.reader import RecordingError, read_run

    try:  # a clear error for a file that is not a run recording
        for path in [args.recording] + ([args.vs] if args.vs is not None else []):
            read_run(path)
    except RecordingError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.kind == "errors":
        out = args.out or args.recording.with_name(args.recording.stem + "-errors.png")
        rms = plot_errors(args.recording, out, args.vs)
        print(f"gcs plot: {out}  (settled rms: " + ", ".join(f"{k} {v:.4f} m" for k, v in rms.items()) + ")")
        return EXIT_OK
    if args.vs is not None:
        raise ConfigError("--vs", None, "overlays are for --kind errors")
    at = _numbers("--at", args.at, float) if args.at else None
    out = args.out or args.recording.with_suffix(".png")
    panels = plot_map(args.recording, out, at)
    print(f"gcs plot: {out}")
    for panel in panels:
        extra = f", {panel.away} away" if panel.away else ""
        print(
            f"  t = {panel.t:7.2f} s  {panel.covering} covering{extra}"
            + ("  (reconfigured)" if panel.reconfigured else "")
        )
    return EXIT_OK


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.bench == "run":
        from gcs.bench.run import bench_run

        return bench_run(args.fleet, args.repeat, args.overrides, args.json, args.baseline)
    if args.bench == "profile":
        from gcs.bench.profile import bench_profile
        from sim_backend.profiles import profile

        try:
            profile(args.vehicle)
        except KeyError as exc:
            raise ConfigError("--vehicle", None, str(exc.args[0])) from None
        return bench_profile(args.vehicle, args.plot, args.json)
    if args.bench == "controller":
        from gcs.bench.controller import bench_controller
        from sim_backend.profiles import profile

        try:
            profile(args.vehicle)
        except KeyError as exc:
            raise ConfigError("--vehicle", None, str(exc.args[0])) from None
        gains = _numbers("--gains", args.gains, float)
        if not gains or min(gains) <= 0 or (args.workers is not None and args.workers < 1):
            raise ConfigError("bench controller", None, "--gains needs positive numbers, --workers at least 1")
        return bench_controller(args.vehicle, args.workers, args.plot, args.json, tuple(gains))
    if args.bench == "soak":
        from gcs.bench.soak import bench_soak

        return bench_soak(args.fleet, args.hours, args.every, args.overrides, args.json)
    if args.bench == "sweep":
        from gcs.bench.sweep import bench_sweep

        if args.runs < 1:
            raise ConfigError("--runs", None, f"must be at least 1, got {args.runs}")
        cores = _numbers("--cores", args.cores, int) if args.cores else None
        if cores is not None and min(cores) < 1:
            raise ConfigError("--cores", None, f"worker counts must be at least 1, got {args.cores}")
        return bench_sweep(args.fleet, args.runs, args.duration, args.overrides, cores, args.json)
    if args.bench == "sitl":
        from gcs.bench.sitl import bench_sitl

        return bench_sitl(args.flight, args.json, args.keep)
    if args.bench == "coverage":
        from gcs.bench.coverage import bench_coverage

        sizes = _numbers("--n", args.n, int)
        sigma = _numbers("--sigma", args.sigma, float)
        mean = _numbers("--mean", args.mean, float) if args.mean else None
        if not sizes or min(sizes) < 1 or len(sigma) not in (1, 2) or min(sigma) <= 0 or (mean and len(mean) != 2):
            raise ConfigError(
                "bench coverage", None, "--n needs sizes >= 1, --sigma one or two positive numbers, --mean x,y"
            )
        sx, sy = sigma[0], sigma[-1]
        return bench_coverage(sizes, args.polygon, (sx, sy), (mean[0], mean[1]) if mean else None, args.seed, args.json)
    from gcs.bench.mavlink import bench_mavlink

    counts = _numbers("--vehicles", args.vehicles, int)
    return bench_mavlink(counts, args.rate, args.duration, max(1, args.per_endpoint), args.json)


def _numbers(option: str, text: str, kind: type) -> list:
    try:
        return [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(option, None, f"expected comma-separated numbers, got {text!r}") from None


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    handlers = {
        "run": _cmd_run,
        "sim": _cmd_sim,
        "inspect": _cmd_inspect,
        "bench": _cmd_bench,
        "plot": _cmd_plot,
        "sweep": _cmd_sweep,
        "tune": _cmd_tune,
    }
    try:
        return handlers[args.command](args)
    except ConfigError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (`| head`): nothing more to say, and no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
