"""Load on `pixelray serve` (bench/run.py's `serve` section).

`CLIENTS` concurrent clients on loopback, each one keep-alive HTTP/1.1 connection fetching
the store's chunk files in a random order for `SECONDS`, as the browser client does: the
requests per second answered, their latency (p50, p99, max), errors (a status other than
200, a short body, a connection failure) and the server's resident memory sampled through
the run. The client is plain asyncio streams in another process, so it costs the server's
two cores as little as a client can.
"""

from __future__ import annotations

import asyncio
import json
import random
import sys
import time
from pathlib import Path


async def _client(host: str, port: int, paths: list[tuple[str, int]], until: float, out: list, errors: list, seed: int) -> None:
    rng = random.Random(seed)
    reader = writer = None
    while time.perf_counter() < until:
        path, size = paths[rng.randrange(len(paths))]
        t0 = time.perf_counter()
        try:
            if writer is None:
                reader, writer = await asyncio.open_connection(host, port)
            writer.write(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
            await writer.drain()
            head = await reader.readuntil(b"\r\n\r\n")
            status = int(head.split(b" ", 2)[1])
            length = 0
            for line in head.split(b"\r\n"):
                if line.lower().startswith(b"content-length:"):
                    length = int(line.split(b":", 1)[1])
            await reader.readexactly(length)
            if status != 200 or length != size:
                errors.append(f"{path}: status {status}, {length} bytes")
            out.append((t0, time.perf_counter() - t0))
        except (OSError, asyncio.IncompleteReadError, ValueError) as e:
            errors.append(f"{path}: {type(e).__name__}")
            if writer is not None:
                writer.close()
            reader = writer = None
    if writer is not None:
        writer.close()


async def _run(host: str, port: int, paths, clients: int, seconds: float) -> dict:
    out: list[float] = []
    errors: list[str] = []
    t0 = time.perf_counter()
    until = t0 + seconds
    await asyncio.gather(*(_client(host, port, paths, until, out, errors, i) for i in range(clients)))
    wall = time.perf_counter() - t0
    lat = sorted(d for _, d in out)
    # Past the first second (every client's connection set up): what a steady load sees.
    steady = sorted(d for t, d in out if t > t0 + 1.0)

    def q(p: float, xs: list[float] = lat) -> float:
        return 1000 * xs[min(len(xs) - 1, int(p * len(xs)))] if xs else float("nan")
    return {"clients": clients, "seconds": round(wall, 2), "requests": len(out), "rps": len(out) / wall, "p50_ms": q(0.5), "p99_ms": q(0.99), "steady_p99_ms": q(0.99, steady), "steady_p999_ms": q(0.999, steady),
            "max_ms": 1000 * lat[-1] if lat else float("nan"), "errors": len(errors), "error_kinds": sorted(set(e.split(": ", 1)[1] for e in errors))[:5]}


def main() -> None:
    """argv: host port clients seconds paths.json (a list of [url path, bytes]); prints JSON."""
    host, port, clients, seconds, listing = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
    paths = [tuple(p) for p in json.loads(Path(listing).read_text())]
    print(json.dumps(asyncio.run(_run(host, port, paths, clients, seconds))))


if __name__ == "__main__":
    main()
