"""The cost of a query through the Python package, beside the Rust
library's (`cargo run --release --example query_cost -- STORE N` runs the
same queries): the median over N queries of stored frames (k 10).

python python/bench_query.py STORE [N]
"""

import sys
import time

import posedb

db = posedb.open(sys.argv[1], read_only=True)
n = int(sys.argv[2]) if len(sys.argv) > 2 else 200
clips = db.list()
times = []
for i in range(n):
    c = clips[i % len(clips)]
    frame = (i * 7919) % c["frames"]
    t = time.perf_counter()
    r = db.query_stored(c["clip"], frame=frame, k=10)
    times.append((time.perf_counter() - t) * 1e3)
    assert r
times.sort()
print(f"python: {n} queries, median {times[n // 2]:.3f} ms, p90 {times[n * 9 // 10]:.3f} ms")
