"""Sweeps as Dask tasks: the same results inline, on a local multi-worker cluster and on an
external scheduler (``vcsim figure --scheduler ADDRESS``)."""

import os
import subprocess
import sys
import time

import cloudpickle
import pytest
from dask.distributed import LocalCluster

from vcsim.cli import main
from vcsim.errors import VcsimError
from vcsim.figures import make_figure
from vcsim.util.sweep import Sweep, map_tasks

cloudpickle.register_pickle_by_value(sys.modules[__name__])   # workers cannot import tests/


def _pid_after_a_nap(_):
    time.sleep(0.3)
    return os.getpid()


def _scaled(x, shared):
    return x * shared["scale"]


def test_inline_keeps_order_and_passes_shared_data():
    assert map_tasks(abs, [-3, 1, -2], scheduler="inline") == [3, 1, 2]
    assert map_tasks(_scaled, [1, 2, 3], scheduler="inline", shared={"scale": 10}) == [10, 20, 30]
    assert map_tasks(abs, [], scheduler="tcp://nowhere:1") == []   # nothing to run, nothing contacted


def test_an_unusable_scheduler_address_is_a_one_line_error():
    with pytest.raises(VcsimError, match="cannot reach Dask scheduler nonsense://x: unknown address scheme"):
        map_tasks(abs, [1], scheduler="nonsense://x")


@pytest.fixture(scope="module")
def inline_figures(tmp_path_factory):
    out = tmp_path_factory.mktemp("inline")
    for name in ("off-axis", "conditioning"):
        make_figure(name, out, scheduler="inline", quick=True)
    return out


def test_local_cluster_uses_several_workers_and_matches_inline(inline_figures, tmp_path):
    with Sweep(None, workers=2) as sweep:
        assert len(set(sweep.map(_pid_after_a_nap, range(6)))) == 2          # two worker processes
        assert sweep.map(_scaled, [1, 2, 3], shared={"scale": 2}) == [2, 4, 6]
        assert sweep.map(abs, [-1, 5, -7]) == [1, 5, 7]                    # results in task order
    # a two-stage figure (solves, then judging with the patterns shared) on the default local cluster
    make_figure("off-axis", tmp_path, scheduler=None, quick=True)
    assert (tmp_path / "off-axis.csv").read_bytes() == (inline_figures / "off-axis.csv").read_bytes()


def test_external_scheduler_via_the_command_line_matches_inline(inline_figures, tmp_path, capsys):
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        code = main(["figure", "conditioning", "--out", str(tmp_path), "--quick",
                     "--scheduler", cluster.scheduler_address])
    assert code == 0, capsys.readouterr().err
    assert "wrote" in capsys.readouterr().out
    assert (tmp_path / "conditioning.csv").read_bytes() == (inline_figures / "conditioning.csv").read_bytes()


# One solve in a fresh process: the operator split into ``blocks`` row blocks on as many threads,
# and BLAS / OpenMP limited to ``blocks`` threads by the environment (as a Dask worker is, to 1).
_SOLVE = """
import hashlib, sys
from concurrent.futures import ThreadPoolExecutor
import vcsim.projection as projection
import vcsim.projection.assembly as assembly
from vcsim.config import load_config
from vcsim.solvers import solve
from vcsim.images.targets import make_target
blocks = int(sys.argv[1])
assembly._THREADS, assembly._POOL = blocks, ThreadPoolExecutor(blocks) if blocks > 1 else None
P = projection.LightFieldProjection(load_config("tablet-300ppi").cropped(24))
result = solve(P, make_target("camera", 24, 24), bias=0.2)
print(len(P._blocks), hashlib.sha256(P.matrix.data.tobytes()).hexdigest(),
      hashlib.sha256(result.pattern.tobytes()).hexdigest())
"""


def _avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            flags = next(line for line in cpuinfo if line.startswith("flags")).split()
    except (OSError, StopIteration):
        return False
    return {"avx2", "fma"} <= set(flags)


def _solve_on(threads: int) -> list[str]:
    env = {**os.environ, **{v: str(threads) for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                                      "MKL_NUM_THREADS")}}
    if _avx2():     # OpenBLAS's AVX2 kernels, whose float32 GEMM rounds differently on 1 and 2 threads
        env["OPENBLAS_CORETYPE"] = "Haswell"
    done = subprocess.run([sys.executable, "-c", _SOLVE, str(threads)], env=env, capture_output=True,
                          text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_a_solve_is_bit_identical_on_one_and_on_two_threads():
    one, two = _solve_on(1), _solve_on(2)
    assert (one[0], two[0]) == ("1", "2")                     # the operator really ran in 1 and in 2 blocks
    assert one[1:] == two[1:]                                 # the same matrix and pattern, bit for bit
