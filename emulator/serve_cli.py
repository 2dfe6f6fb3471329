"""``fp-emulator serve``: plain autopilots, or autopilots in a world with LiDARs.

Without ``--forest``, ``--world`` or ``--mission`` this is the autopilot server of
:mod:`emulator.autopilot.server` alone (and imports nothing heavier). With one, the world
is built (from the flags, or from the mission file, which the mission harness reads:
:func:`emulator.harness.setup.mission_world_setup`) and
:class:`emulator.lidar_service.LidarService` streams each vehicle's scans; see
``fp-emulator serve --help`` for the ports.
"""

from __future__ import annotations

import argparse
import sys

from emulator.autopilot.server import serve


def serve_cli(args: argparse.Namespace) -> int:
    """``fp-emulator serve``: plain autopilots, or with a world and LiDARs when
    ``--forest``, ``--world`` or ``--mission`` is given."""
    if not args.mission:
        args.vehicles = 1 if args.vehicles is None else args.vehicles
        args.flavor = args.flavor or "px4"
    if not (args.world or args.forest or args.mission):
        return serve(args)
    if not 1 <= args.scan_base_port <= 65535 - (args.vehicles or 1):
        print(f"fp-emulator serve: --scan-base-port {args.scan_base_port} leaves no room "
              f"for the vehicles", file=sys.stderr)
        return 2
    # a world needs Open3D (and a mission fp_flight): imported only when asked for
    from emulator.lidar_service import LidarService, cli_world_setup, describe_sensor
    from emulator.world import WorldError

    try:
        if args.mission:
            from emulator.harness.setup import mission_world_setup

            setup = mission_world_setup(args.mission, args)
        else:
            setup = cli_world_setup(args)
    except WorldError as err:
        print(f"fp-emulator serve: {err}", file=sys.stderr)
        return 2
    services: list[LidarService] = []

    def attach(server) -> None:
        service = LidarService(setup, server.fleet.vehicles, server.clock)
        service.attach(server.fleet)
        services.append(service)
        if not args.quiet:
            print(f"world {setup.world.name}: {setup.world.triangle_count} triangles, "
                  f"{describe_sensor(setup.sensor)}, scans of "
                  f"vehicle i to udp {setup.scan_host}:{setup.scan_base_port}+i", flush=True)

    try:
        return serve(args, setup=attach,
                     configs=setup.vehicle_configs(args.flavor, args.signing_key))
    finally:
        for s in services:
            s.close()
            if s.errors:
                print(f"fp-emulator serve: {s.errors} LiDAR sweep error(s), last: "
                      f"{s.last_error}", file=sys.stderr)


__all__ = ["serve_cli"]
