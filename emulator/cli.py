"""``fp-emulator``: serve emulated autopilots, or run a whole mission.

Exit codes: 0 success, 1 the mission ran but failed its criterion, 2 bad input.
"""

from __future__ import annotations

import argparse
import sys

from emulator.autopilot.flavors import FLAVORS
from emulator.errors import UsageError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fp-emulator", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    serve = sub.add_parser(
        "serve", help="serve N emulated autopilots over MAVLink",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="ports (vehicle i = 0..N-1):\n"
               "  PX4        vehicle i sends MAVLink to udp 127.0.0.1:(base 14540)+i and\n"
               "             answers whoever talks to it (udpin://0.0.0.0:14540)\n"
               "  ArduPilot  vehicle i is a TCP server on 127.0.0.1:(base 5760)+10*i\n"
               "  LiDAR      with a world, vehicle i's scans go as UDP to\n"
               "             127.0.0.1:(scan base 7400)+i (fp-flight fly --lidar\n"
               "             udp://127.0.0.1:7400); wire format: emulator/sensors/stream.py\n"
               "with a world, an airborne vehicle touching an obstacle crashes (disarms)")
    serve.add_argument("--vehicles", type=int, default=None,
                       help="number of vehicles (default 1, or the mission's team)")
    serve.add_argument("--flavor", choices=sorted(FLAVORS), default=None,
                       help="autopilot flavour (default px4, or the mission's)")
    serve.add_argument("--world", default=None, help="mesh file (PLY/OBJ/STL) of the world")
    serve.add_argument("--forest", choices=["sparse", "mid", "dense", "multi"], default=None,
                       help="a generated forest (50 m x 50 m, or the mission's size)")
    serve.add_argument("--mission", default=None,
                       help="mission file (TOML): world, start poses, sensor and team from it")
    serve.add_argument("--scan-base-port", type=int, default=7400,
                       help="UDP port of vehicle 0's LiDAR scans (vehicle i: +i)")
    serve.add_argument("--speedup", type=float, default=1.0)
    serve.add_argument("--duration", type=float, default=None,
                       help="stop after this many simulated seconds (default: run until ^C)")
    serve.add_argument("--signing-key", default=None,
                       help="require MAVLink 2 signing with this key: 64 hex digits, a file "
                            "of them or of 32 bytes, or a passphrase (SHA-256'd)")
    serve.add_argument("--no-gps", action="store_true",
                       help="autopilots without GPS: local position from the ODOMETRY they are "
                            "sent (also a mission's [autopilot] gps = false)")
    serve.add_argument("--seed", type=int, default=0)
    serve.add_argument("--base-port", type=int, default=None,
                       help="first port (default: PX4 14540 = udp i+0.., ArduPilot 5760 = "
                            "tcp +10*i)")
    serve.add_argument("--status-interval", type=float, default=5.0,
                       help="wall seconds between status lines (0: none)")
    serve.add_argument("--quiet", action="store_true", help="no status lines or events")

    run = sub.add_parser("run", help="run a whole mission (lockstep by default)")
    run.add_argument("mission", help="mission file (TOML)")
    run.add_argument("--out", default="logs")
    run.add_argument("--seed", type=int, default=None)
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY=VALUE")
    run.add_argument("--realtime", action="store_true",
                     help="separate agent processes over real sockets, in real time")
    run.add_argument("--sitl", default=None, metavar="PATH",
                     help="fly real SITLs in real time, one instance per drone: the "
                          "arducopter binary or PX4's run_px4_sih.sh")
    run.add_argument("--sitl-speedup", type=float, default=1.0, metavar="X",
                     help="SITL speed during the flight (default 1: fp-flight fly runs on "
                          "the wall clock); it boots at 10x until armable")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--foxglove", default=None, metavar="[HOST:]PORT",
                     help="stream the log live over foxglove.websocket.v1 (host 127.0.0.1)")
    run.add_argument("--threads", type=int, default=None,
                     help="lockstep: step the drones on N threads (default: min(cores, drones))")

    sensors = sub.add_parser(
        "sensors", help="the mission's world and LiDARs for drones flown by real autopilots",
        description="Cast each drone's LiDAR from the pose its real autopilot reports "
                    "(SIM_STATE truth of a SITL), detect collisions (crash: force disarm) "
                    "and log ground truth.")
    sensors.add_argument("--follow", required=True, metavar="URL[,URL...]",
                         help="drone i's autopilot, a second MAVLink connection (ArduCopter "
                              "SITL -I k: tcp://127.0.0.1:5762+10k)")
    sensors.add_argument("--mission", required=True, help="mission file (TOML)")
    sensors.add_argument("--lidar-base", type=int, default=7400, metavar="PORT",
                         help="UDP port of drone 0's scans on 127.0.0.1 (drone i: +i)")
    sensors.add_argument("--home", default=None, metavar="LAT,LON,ALT",
                         help="the world origin's geodetic point, e.g. --home=-35.36,149.16,584 "
                              "(default: each drone's first truth sample is its start)")
    sensors.add_argument("--out", default="logs", help="folder for the truth log")
    sensors.add_argument("--duration", type=float, default=None,
                         help="stop after this many wall seconds (default: run until ^C)")

    bench = sub.add_parser("bench", help="run the paper's experiment grid (Table I, Fig. 6) "
                           "or its K-means ablation")
    bench.add_argument("action", choices=["table1", "paper", "ablation"],
                       help="table1: a forest per seed, LiDAR for all; paper: the paper setup; "
                       "ablation: DP-GMM vs hard K-means, 2 drones, hall + the four forests")
    bench.add_argument("--densities", nargs="+", default=["sparse", "mid", "dense", "multi"])
    bench.add_argument("--teams", nargs="+", type=int, default=[1, 3, 4, 6, 8, 10])
    bench.add_argument("--planners", nargs="+", default=["fame", "froshe"])
    bench.add_argument("--fp", choices=["both", "on", "off"], default="both")
    bench.add_argument("--ranges", nargs="+", type=float, default=None,
                       help="radio ranges in m (Fig. 6; default unlimited)")
    bench.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per cell")
    bench.add_argument("--jobs", type=int, default=None, help="processes (default: cores)")
    bench.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on a Dask cluster (e.g. tcp://host:8786; needs the "
                       "'cluster' extra, fp-flight on every worker and --out on a shared "
                       "filesystem) instead of local processes")
    bench.add_argument("--out", default="logs/bench")
    bench.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE", nargs="+")
    bench.add_argument("--time-limit", type=float, default=None, help="sim s per run")
    bench.add_argument("--quiet", action="store_true", help="no progress bar")
    from emulator.harness.bench_ablation_args import add_ablation_arguments

    add_ablation_arguments(bench)
    return p


def main(argv: list[str] | None = None) -> int:
    """The ``fp-emulator`` command; its exit code."""
    args = _parser().parse_args(argv)
    try:  # each command imports only what it needs (plain serve: the autopilot server)
        if args.command == "serve":
            from emulator.serve_cli import serve_cli

            return serve_cli(args)
        if args.command == "bench" and args.action == "ablation":
            from emulator.harness.bench_ablation import ablation_cli

            return ablation_cli(args)
        if args.command == "bench":
            from emulator.harness.bench import bench_cli

            return bench_cli(args)
        if args.command == "sensors":
            from emulator.harness.sensors_cli import sensors_cli

            return sensors_cli(args)
        from emulator.harness.run_cli import run_cli

        return run_cli(args)
    except UsageError as err:
        print(f"fp-emulator {args.command}: {err}", file=sys.stderr)
        return 2
    except ValueError as err:
        # fp_flight's BadInput (mission files) is a ValueError with a one-line message.
        if type(err).__name__ in {"BadInput", "MissionError"}:
            print(f"fp-emulator {args.command}: {err}", file=sys.stderr)
            return 2
        raise
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
