"""`runout run` imports matplotlib, the writers and the result's models in a thread from
the run's first progress event on, not before: the imports and the kernel load before the stepping hold the GIL, and only the
step loop gives it up (runout.interfaces.cli_common.preload_once_stepping), and while it
imports the GIL's switch interval is shorter, then restored. In a fresh
interpreter, since the test process has imported matplotlib long ago."""

import subprocess
import sys
import textwrap


def test_the_plots_import_starts_at_the_first_event_and_events_still_reach_the_caller():
    code = textwrap.dedent("""
        import sys, threading
        from runout.interfaces.cli_common import preload_once_stepping

        seen = []
        interval = sys.getswitchinterval()
        progress = preload_once_stepping(seen.append)
        from runout.interfaces.cli_common import PRELOADED_MODULES
        assert not [m for m in (*PRELOADED_MODULES, "matplotlib") if m in sys.modules]
        assert threading.active_count() == 1
        progress("first")
        progress("second")
        for thread in threading.enumerate():
            if thread.name == "preload":
                thread.join()
        assert seen == ["first", "second"], seen
        assert all(m in sys.modules for m in PRELOADED_MODULES)
        assert sys.getswitchinterval() == interval  # the import's shorter interval undone
        assert [t.name for t in threading.enumerate()] == ["MainThread"]

        quiet = preload_once_stepping(None)  # --quiet: no progress shown, still preloads
        quiet("event")

        # told so, it also loads the observables' machine code (before the imports)
        from engine.observables import coarse_grain, profiles, runout
        kernels = (runout._bfs_cluster, profiles._profile, coarse_grain._deposit)
        assert [k.signatures for k in kernels] == [[], [], []]
        with_observables = preload_once_stepping(None, True)
        with_observables("event")
        for thread in threading.enumerate():
            if thread.name == "preload":
                thread.join()
        assert all(k.signatures for k in kernels)
        print("ok")
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


def test_a_run_imports_what_it_writes_with_only_beside_its_step_loop():
    """Before the first step a run imports none of the result's models, the writers it
    needs only at the end, matplotlib, cffi or h5py (the frames file is made at the first
    frame); asked for by name they all import."""
    code = textwrap.dedent("""
        import sys
        import runout.interfaces.cli, runout.pipeline, runout.ensemble
        from runout.interfaces.cli_common import PRELOADED_MODULES
        later = [*PRELOADED_MODULES, "api_schemas.study", "runout.study", "matplotlib", "cffi", "h5py"]
        early = [m for m in later if m in sys.modules]
        from api_schemas import RunResult, StudyRequest, StudyResult
        from runout.writers import read_result_h5, write_csv_tables, write_paraview, write_vtk
        import api_schemas, runout.writers
        names = {"RunResult", "StudyResult"} <= set(dir(api_schemas)) and "write_vtk" in dir(runout.writers)
        print(early, RunResult.__module__, StudyResult.__module__, write_vtk.__module__, names)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["[]", "api_schemas.result", "api_schemas.study", "runout.writers.vtk", "True"]


def test_the_kernel_load_leaves_the_observables_to_the_preload_when_told():
    """`runout run` loads the observables' machine code beside the settling
    (run_request's observables_loaded_beside): the kernel load before it leaves them
    alone, and still sets numba's first dispatch up, which it counts in compile_time_s."""
    code = textwrap.dedent("""
        from api_schemas import get_preset
        from engine.observables import coarse_grain, profiles, runout
        from runout.pipeline import _load_kernels
        kernels = (runout._bfs_cluster, profiles._profile, coarse_grain._deposit)
        request = get_preset("paper-mono-a1.1")
        _load_kernels(request, observables=False)
        beside = [bool(k.signatures) for k in kernels]
        _load_kernels(request)
        print(beside, [bool(k.signatures) for k in kernels])
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("] [") == ["[False, False, False", "True, True, True]\n"]
