"""Throughput of the pure codecs, against what a 115200-baud link can deliver.

Measures, in the same run:

- ``UplinkDecoder.feed`` on a stream of valid packets and on random bytes [MB/s];
- ``TelemetryDecoder.feed`` (splitter + parser) on full-profile and basic-profile lines
  [MB/s and lines/s];
- ``format_full`` (what the simulated vehicle pays per tick) [lines/s];
- baseline: ``bytes.split`` over the same downlink stream (the cost of touching the bytes).

The headroom column is throughput over the most a 115200-baud 8N1 link carries (11.5 kB/s).

Usage: ``.venv/bin/python benchmarks/bench_protocol_decoders.py [--megabytes 4]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from tqdm import tqdm

from quadgs.protocol.downlink import (
    FULL_FIELDS,
    TelemetryDecoder,
    format_basic,
    format_fields_header,
    format_full,
)
from quadgs.protocol.uplink import Packet, UplinkDecoder

LINK_BYTES_PER_S = 115200 / 10
CHUNK = 64  # what a serial read or a zenoh sample typically hands over


def full_stream(n_lines: int, rng: np.random.Generator) -> bytes:
    values = rng.uniform(-1.0, 1.0, size=(n_lines, len(FULL_FIELDS)))
    values[:, 0] = np.arange(n_lines) * 20
    lines = [format_fields_header()] + [format_full(row) for row in values]
    return b"".join(lines)


def timed(label: str, data: bytes, work) -> float:
    """Seconds ``work`` takes over ``data`` fed in CHUNK-byte pieces (best of 3)."""
    best = float("inf")
    for _ in tqdm(range(3), desc=label, leave=False):
        t0 = time.perf_counter()
        work(data)
        best = min(best, time.perf_counter() - t0)
    return best


def feed_all(decoder_factory):
    def work(data: bytes) -> None:
        decoder = decoder_factory()
        for i in range(0, len(data), CHUNK):
            decoder.feed(data[i : i + CHUNK])

    return work


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megabytes", type=float, default=4.0, help="stream size per case")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    size = int(args.megabytes * 1e6)

    n_lines = size // 130
    full = full_stream(n_lines, rng)
    basic = b"".join(format_basic(h, w) for h, w in rng.uniform(-2, 2, size=(size // 11, 2)))
    packets = b"".join(
        Packet(int(v), int(x)).to_bytes() for v, x in rng.integers(1, 8, size=(size // 3, 2))
    )
    noise = rng.integers(0, 256, size=size, dtype=np.uint8).tobytes()

    t0 = time.perf_counter()
    format_lines = min(n_lines, 20000)
    full_stream(format_lines, rng)
    format_rate = format_lines / (time.perf_counter() - t0)

    rows = [
        ("uplink decoder, valid packets", packets, feed_all(UplinkDecoder)),
        ("uplink decoder, random bytes", noise, feed_all(UplinkDecoder)),
        ("telemetry decoder, full lines", full, feed_all(TelemetryDecoder)),
        ("telemetry decoder, basic lines", basic, feed_all(TelemetryDecoder)),
        ("baseline: bytes.split on full lines", full, lambda d: d.split(b"\n")),
    ]
    print(f"{'case':38} {'MB/s':>8} {'lines/s':>10} {'x 115200 baud':>14}")
    for label, data, work in rows:
        seconds = timed(label, data, work)
        rate = len(data) / seconds
        lines = data.count(b"\n") / seconds
        lines_text = f"{lines:10.0f}" if lines else f"{'':>10}"
        print(f"{label:38} {rate / 1e6:8.2f} {lines_text} {rate / LINK_BYTES_PER_S:14.0f}")
    print(f"{'format_full (simulated vehicle)':38} {'':>8} {format_rate:10.0f} {'':>14}")


if __name__ == "__main__":
    main()
