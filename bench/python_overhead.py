"""The Python module's overhead on bunny00 × 100: cleave.Shatterer(...).shatter(pieces=100) against the
same C++ call in bench_shatter (BM_ShattererBunny/100: one Shatterer, seeds 1, 2, 3 in turn), run one
after the other, alternating, on the same machine. Prints both medians and the ratio.

  PYTHONPATH=build/python /usr/bin/python3 bench/python_overhead.py build/bin/bench_shatter CGAL_MESHES [ROUNDS]
"""
import json
import os
import statistics
import subprocess
import sys
import time

import cleave

bench, cgal = sys.argv[1], sys.argv[2]
rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 3
s = cleave.Shatterer(cleave.load(os.path.join(cgal, "bunny00.off")))
py, cpp = [], []
for r in range(rounds):
    for k in range(3):
        t = time.perf_counter()
        s.shatter(pieces=100, uniform=True, seed=1 + k)
        py.append(time.perf_counter() - t)
    out = subprocess.run([bench, "--benchmark_filter=BM_ShattererBunny/100/", "--benchmark_repetitions=3",
                          "--benchmark_format=json"], capture_output=True, text=True, check=True,
                         env=dict(os.environ, CLEAVE_CGAL_MESHES=cgal)).stdout
    cpp += [b["real_time"] / 1000.0 for b in json.loads(out)["benchmarks"] if b.get("run_type") == "iteration"]
p, c = statistics.median(py), statistics.median(cpp)
print("Python cleave.Shatterer.shatter: median %.1f ms of %d" % (1000 * p, len(py)))
print("C++    Shatterer::shatter:       median %.1f ms of %d" % (1000 * c, len(cpp)))
print("overhead: %+.1f%%" % (100 * (p / c - 1)))
