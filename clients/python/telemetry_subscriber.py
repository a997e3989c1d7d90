#!/usr/bin/env python3
"""Subscribe to a running sixbar instance's telemetry over iceoryx2 and print the frames.

    python3 telemetry_subscriber.py --instance demo-1234            # a line per frame
    python3 telemetry_subscriber.py --instance x --json --count 100 # JSON lines, then exit
    python3 telemetry_subscriber.py --instance x --plot com.png     # centre-of-mass path (matplotlib)

Needs the `iceoryx2==0.10.0` package (requirements.txt). The frame layout is mirrored with
ctypes in sixbar_frames.py; iceoryx2 connects this subscriber to the Rust plant because the type
name, size and alignment agree. The subscriber blocks in a WaitSet on the telemetry event
service; Ctrl-C ends it.
"""

import argparse
import json
import os
import struct
import sys

import iceoryx2 as iox2

from sixbar_frames import PROTOCOL_VERSION, TelemetryFrame

# the quality of service the Rust side asks for (crates/sixbar-ipc, `Wire for TelemetryFrame`):
# whoever comes first creates the service, so both must ask for the same
BUFFER, HISTORY, MAX_PUBLISHERS, MAX_SUBSCRIBERS, MAX_NODES = 64, 1, 4, 8, 16


def open_telemetry(instance: str, prefix: str):
    """The node, subscriber, listener and WaitSet for `sixbar/<instance>/telemetry`."""
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(prefix)
    node = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new("sixbar-python-telemetry"))
        .config(config)
        .create(iox2.ServiceType.Ipc)
    )
    name = iox2.ServiceName.new(f"sixbar/{instance}/telemetry")
    service = (
        node.service_builder(name)
        .publish_subscribe(TelemetryFrame)
        .enable_safe_overflow(True)
        .subscriber_max_buffer_size(BUFFER)
        .history_size(HISTORY)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
    )
    subscriber = service.subscriber_builder().buffer_size(BUFFER).create()
    events = (
        node.service_builder(name)
        .event()
        .max_notifiers(MAX_PUBLISHERS + 2)
        .max_listeners(MAX_SUBSCRIBERS + 2)
        .max_nodes(MAX_NODES)
        .open_or_create()
    )
    listener = events.listener_builder().create()
    waitset = iox2.WaitSetBuilder.new().create(iox2.ServiceType.Ipc)
    guard = waitset.attach_notification(listener)
    return node, service, subscriber, events, listener, waitset, guard


def f64_bits(v: float) -> int:
    """The IEEE-754 bit pattern of a double, for exact comparisons."""
    return struct.unpack("<Q", struct.pack("<d", v))[0]


def frame_record(f: TelemetryFrame) -> dict:
    """The frame as plain data; `node_position_bits` has the exact bits of every coordinate
    (a JSON reader need not parse floats correctly rounded)."""
    return {
        "session": f.header.session,
        "sequence": f.header.sequence,
        "time_us": f.time_us,
        "answers_sequence": f.answers_sequence,
        "node_position_m": f.nodes(),
        "node_position_bits": [[f64_bits(c) for c in p] for p in f.node_position_m],
        "center_of_mass_m": list(f.center_of_mass_m),
        "bar_length_m": list(f.bar_length_m),
        "actuator_force_n": list(f.actuator_force_n),
        "string_tension_n": list(f.string_tension_n),
        "ground_contact": f.ground_contact,
        "flags": f.flags,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instance", default="default")
    ap.add_argument("--prefix", default=os.environ.get("SIXBAR_IOX2_PREFIX", "iox2_"))
    ap.add_argument("--count", type=int, default=0, help="stop after this many frames (0: never)")
    ap.add_argument("--timeout", type=float, default=0.0, help="stop after this many seconds without a frame (0: never)")
    ap.add_argument("--json", action="store_true", help="one JSON object per frame")
    ap.add_argument("--plot", metavar="PNG", help="plot the centre-of-mass path to this file at the end")
    args = ap.parse_args()

    _node, _service, subscriber, _events, listener, waitset, _guard = open_telemetry(args.instance, args.prefix)
    if not args.json:
        print(f"listening on sixbar/{args.instance}/telemetry (prefix {args.prefix})", file=sys.stderr)
    received, silent, path = 0, 0.0, []
    tick = 0.1
    while args.count == 0 or received < args.count:
        _, result = waitset.wait_and_process_with_timeout(iox2.Duration.from_secs_f64(tick))
        if result in (iox2.WaitSetRunResult.Interrupt, iox2.WaitSetRunResult.TerminationRequest):
            break
        listener.try_wait()
        got = 0
        while args.count == 0 or received < args.count:
            sample = subscriber.receive()
            if sample is None:
                break
            frame = TelemetryFrame.from_buffer_copy(sample.payload().contents)
            del sample
            if frame.header.version != PROTOCOL_VERSION:
                print(f"skipping a frame of protocol version {frame.header.version}", file=sys.stderr)
                continue
            got += 1
            received += 1
            path.append(list(frame.center_of_mass_m))
            if args.json:
                print(json.dumps(frame_record(frame)), flush=True)
            else:
                x, y, z = frame.center_of_mass_m
                print(f"#{frame.header.sequence} t={frame.time_us / 1e6:.3f}s com=({x:.4f}, {y:.4f}, {z:.4f}) m "
                      f"contacts={frame.ground_contact:012b} n1={[round(c, 4) for c in frame.node_position_m[0]]}")
        silent = 0.0 if got else silent + tick
        if args.timeout and silent >= args.timeout:
            break
    if args.plot and path:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        xs, ys = [p[0] for p in path], [p[1] for p in path]
        plt.plot(xs, ys)
        plt.xlabel("x (m)")
        plt.ylabel("y (m)")
        plt.title(f"centre of mass, sixbar/{args.instance}")
        plt.axis("equal")
        plt.savefig(args.plot, dpi=100)
    return 0 if received else 1


if __name__ == "__main__":
    sys.exit(main())
