"""Campaign runs on a Dask cluster (``scripts/ftc campaign --backend dask [--address ADDR]``).

Why Dask (distributed) and not Ray: a campaign is a bag of independent, seeded runs, so all it
needs is "map this function over these specs on many machines, give me the results as they
finish"; Dask's ``Client.map`` / ``as_completed`` is exactly that, it is pure Python apart from
msgpack, psutil and tornado (17 wheels, about 30 MB installed, 12 s from PyPI measured here:
``requirements/cluster.txt``), its ``LocalCluster`` starts in a test in about two seconds, and an existing cluster is one ``dask scheduler`` and a
``dask worker`` per machine. Ray brings a 60+ MB binary wheel, its own object store and a
dashboard process for the same map.

The runs are the local ones (:func:`ftc_tools.campaign.run_or_crash`: deterministic for a
spec, a raising run returns its crash record), so a campaign gives the same rows on any
backend and any worker count. Workers must import this project (the same venv, or the same
install on every machine). Not installed by default: ``scripts/setup --with-cluster``
installs it, and so does the first use of ``--backend dask`` inside the project's venv.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

#: the extra's pinned requirements (repository root / requirements / cluster.txt)
CLUSTER_REQUIREMENTS = Path(__file__).resolve().parents[3] / "requirements" / "cluster.txt"


def _project_venv() -> bool:
    """True when this Python is the project's own venv (``scripts/setup``'s .venv)."""
    return Path(sys.prefix).resolve() == (CLUSTER_REQUIREMENTS.parents[1] / ".venv").resolve()


def ensure_installed(say: Callable[[str], None] = lambda text: print(text, file=sys.stderr)) -> None:
    """Make ``distributed`` importable: installed from requirements/cluster.txt on first use
    in the project's venv; elsewhere (a system ROS install) a ValueError says what to install."""
    try:
        import distributed  # noqa: F401
        return
    except ImportError:
        pass
    if not _project_venv() or not CLUSTER_REQUIREMENTS.is_file():
        raise ValueError("the dask backend needs dask[distributed]: pip install -r "
                         f"{CLUSTER_REQUIREMENTS} (or scripts/setup --with-cluster)")
    say(f"campaign: installing the cluster extra ({CLUSTER_REQUIREMENTS.name}: dask, distributed) "
        "on first use of --backend dask")
    result = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                             "-r", str(CLUSTER_REQUIREMENTS)], capture_output=True, text=True)
    if result.returncode != 0:
        tail = " ".join(result.stderr.strip().splitlines()[-2:])
        raise ValueError(f"installing {CLUSTER_REQUIREMENTS} failed: {tail}")
    import importlib
    importlib.invalidate_caches()


def _blas_one_thread() -> None:
    from ftc_tools.campaign import _single_threaded_blas
    _single_threaded_blas()


def execute_dask(specs: Sequence[Any], config: Any, workers: int, address: Optional[str] = None,
                 on_result: Optional[Callable[[int], None]] = None) -> tuple[dict[int, dict], bool]:
    """Run ``specs`` on the Dask cluster at ``address`` (a scheduler, e.g. tcp://host:8786), or
    on a local cluster of ``workers`` single-threaded worker processes started here. Returns
    (spec index -> result, interrupted); on Ctrl-C the pending runs are cancelled and the
    finished ones returned."""
    ensure_installed()
    import logging

    from distributed import Client, LocalCluster, as_completed

    from ftc_tools.campaign import run_or_crash

    cluster = None
    if address is None:
        # one BLAS thread per worker process, as the local backend's (campaign._single_threaded_blas)
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    results: dict[int, dict] = {}
    interrupted = False
    client = Client(cluster if cluster is not None else address, timeout="30s")
    futures = []
    try:
        client.run(_blas_one_thread)
        shared = client.scatter(config, broadcast=True)
        futures = client.map(run_or_crash, list(specs), [shared] * len(specs), pure=False)
        for future in as_completed(futures):
            result = future.result()
            results[result["index"]] = result
            if on_result:
                on_result(len(results))
    except KeyboardInterrupt:
        interrupted = True
        client.cancel(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return results, interrupted
