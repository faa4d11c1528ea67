#!/usr/bin/env bash
# The GPU checks (issue 16, item 3), one script, under 5 minutes on a machine with an NVIDIA GPU:
#   1. set up (a venv with the package; VCSIM_WHEELS=DIR installs from a wheel folder, for a
#      machine without the network; an existing .venv is used as it is);
#   2. the card, and Dr.Jit's CUDA back-end found;
#   3. `vcsim bench solve` at 256^2 x 5x5 views: NumPy and Dr.Jit CUDA side by side (medians of 5),
#      and the solves per second of each (the goal: >= 30 on the GPU);
#   4. the tests of the Dr.Jit solve and the Mitsuba renders, which pick cuda_ad_rgb on a GPU.
# Writes gpu_bench_solve.txt/.json into $OUT (default: the current folder).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-.}"
if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
    .venv/bin/pip install -q ${VCSIM_WHEELS:+--no-index --find-links "$VCSIM_WHEELS"} '.[test]'
fi
. .venv/bin/activate
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
python -c "import drjit as dr, sys; sys.exit(0 if dr.has_backend(dr.JitBackend.CUDA) else 'Dr.Jit finds no CUDA device')"
timeout 150 vcsim bench solve --sizes 256 --pipelines fast fast_cuda --repeats 5 --json > "$out/gpu_bench_solve.json"
python - "$out/gpu_bench_solve.json" <<'PY' | tee "$out/gpu_bench_solve.txt"
import json, sys
from vcsim.bench.solve import format_table
rows = json.load(open(sys.argv[1]))
print(format_table(rows))
for r in rows:
    print(f"{r['pipeline']}: {1 / r['solve_s']:.1f} solves per second at {r['pinholes']} (solve only, P resident)")
PY
timeout 150 python -m pytest -q -x tests/test_backends.py tests/test_render.py tests/test_photograph_loop.py
