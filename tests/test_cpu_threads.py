"""Worker threads: results in order, progress and interruption on the calling thread, one torch thread each;
kernel modules load where numba does, and without it are None after one warning per process."""

import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest
import torch

from tex4d_core import cpu_threads
from tex4d_core.cpu_threads import map_on_workers, one_torch_thread
from tex4d_core.errors import Tex4DInterrupted
from tex4d_core.host_hooks import LibraryHost, use_host

REPO_ROOT = Path(__file__).resolve().parents[1]


def test_results_come_in_order_and_progress_counts_them_on_the_calling_thread():
    caller, done, threads = threading.get_ident(), [], set()

    def work(index):
        time.sleep(0.002 * (index % 3))  # later items may finish first
        threads.add(threading.get_ident())
        return index * index, torch.get_num_threads()

    results = map_on_workers(work, 20, lambda n: done.append((n, threading.get_ident())), workers=3)
    assert [square for square, _ in results] == [i * i for i in range(20)]
    assert {count for _, count in results} == {1}  # one torch thread in each worker
    assert done == [(n, caller) for n in range(1, 21)]
    assert caller not in threads


def test_only_two_items_per_worker_are_submitted_ahead():
    submitted, ahead = [0], []

    class Counting(LibraryHost):
        def check_interrupted(self):  # called on the calling thread before each item is submitted
            submitted[0] += 1

    with use_host(Counting()):
        map_on_workers(lambda index: time.sleep(0.002), 12, lambda n: ahead.append(submitted[0] - n), workers=2)
    assert submitted[0] == 12 and max(ahead) <= 4


def test_an_interruption_stops_submitting_and_a_failure_reaches_the_caller():
    started = []

    class StopAfter(LibraryHost):
        def check_interrupted(self):
            if len(started) >= 3:
                raise Tex4DInterrupted()

    with use_host(StopAfter()), pytest.raises(Tex4DInterrupted):
        map_on_workers(lambda index: started.append(index), 100, workers=1)
    assert len(started) < 100

    def fail(index):
        if index == 2:
            raise ValueError("item 2")
        return index

    with pytest.raises(ValueError, match="item 2"):
        map_on_workers(fail, 5, workers=2)


def test_one_torch_thread_restores_the_count():
    before = torch.get_num_threads()
    with one_torch_thread():
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before


@pytest.mark.parametrize("inference", [True, False])
def test_workers_run_in_the_callers_inference_mode(inference):
    with torch.inference_mode(inference):
        frames = torch.zeros(4, 3)  # an inference tensor under inference mode: in-place writes need it too
        modes = map_on_workers(lambda index: (frames[index].fill_(index), torch.is_inference_mode_enabled())[1], 4)
    assert modes == [inference] * 4 and frames[:, 0].tolist() == [0.0, 1.0, 2.0, 3.0]


@pytest.fixture
def fresh_numba_check():
    cpu_threads._numba_loads.cache_clear()
    yield
    cpu_threads._numba_loads.cache_clear()


def test_a_kernel_module_loads_where_numba_does(fresh_numba_check):
    module = cpu_threads.kernel_module("views.depth_image_kernel")
    assert module is not None and hasattr(module, "grey_depth_levels")


def test_without_numba_every_kernel_is_none_after_one_warning(fresh_numba_check, monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)  # `import numba` now fails
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert cpu_threads.kernel_module("views.depth_image_kernel") is None
        assert cpu_threads.kernel_module("uv.layout_kernel") is None
    assert len(caught) == 1 and "pip install numba" in str(caught[0].message)


def test_kernels_load_from_the_cache_under_whatever_name_the_pack_is_imported(tmp_path):
    """ComfyUI imports the pack under its folder's path, the command line as tex4d_core: a kernel
    cached under one name must not be loaded under the other (numba's entries name their module,
    which the other process cannot import)."""
    as_tex4d_core = f"import sys; sys.path.insert(0, {str(REPO_ROOT)!r}); import tex4d_core.views.raster_kernel"
    as_another_name = (  # as ComfyUI does, under a name that is not importable elsewhere
        "import importlib, importlib.util, sys\n"
        f"core = {str(REPO_ROOT / 'tex4d_core')!r}\n"
        "spec = importlib.util.spec_from_file_location('/custom_nodes/pack', core + '/__init__.py', "
        "submodule_search_locations=[core])\n"
        "sys.modules[spec.name] = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(sys.modules[spec.name])\n"
        "importlib.import_module(spec.name + '.views.raster_kernel')\n"
    )
    environment = {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    for script in (as_tex4d_core, as_another_name, as_tex4d_core):  # each finds the other's entries
        run = subprocess.run(
            [sys.executable, "-c", script], cwd=tmp_path, env=environment, capture_output=True, text=True
        )
        assert run.returncode == 0, run.stderr[-2000:]
    assert len(list((tmp_path / "cache").glob("kernels-*"))) == 2


def test_kernels_start_loading_on_a_background_thread_once():
    """start_loading_kernels (called while xatlas runs in its child process) imports numba and the
    rasteriser's kernel module on a thread of its own, once per process: in a fresh interpreter, the
    module is there after that thread ends, and a second call starts no other thread."""
    script = (
        f"import sys, threading; sys.path.insert(0, {str(REPO_ROOT)!r})\n"
        "from tex4d_core import cpu_threads\n"
        "assert 'numba' not in sys.modules\n"
        "cpu_threads.start_loading_kernels(); cpu_threads.start_loading_kernels()\n"
        "loaders = [t for t in threading.enumerate() if t.name == 'tex4d-kernels']\n"
        "assert len(loaders) == 1 and loaders[0].daemon, loaders\n"
        "loaders[0].join(600)\n"
        "assert 'tex4d_core.views.raster_kernel' in sys.modules\n"
    )
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
