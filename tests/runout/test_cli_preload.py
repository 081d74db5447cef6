"""`runout run` imports matplotlib, the writers and the result's models in a thread from
the run's first progress event on, not before: the imports and the kernel load before the stepping hold the GIL, and only the
step loop gives it up (runout.cli_common.preload_once_stepping), and while it
imports the GIL's switch interval is shorter, then restored. In a fresh
interpreter, since the test process has imported matplotlib long ago."""

import subprocess
import sys
import textwrap


def test_the_plots_import_starts_at_the_first_event_and_events_still_reach_the_caller():
    code = textwrap.dedent("""
        import sys, threading
        from runout.cli_common import preload_once_stepping

        seen = []
        interval = sys.getswitchinterval()
        progress = preload_once_stepping(seen.append)
        from runout.cli_common import PRELOADED_MODULES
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
        print("ok")
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


def test_a_run_imports_what_it_writes_with_only_beside_its_step_loop():
    """Before the first step a run imports none of the result's models, the writers it
    needs only at the end, matplotlib or cffi; asked for by name they all import."""
    code = textwrap.dedent("""
        import sys
        import runout.cli, runout.pipeline, runout.ensemble
        from runout.cli_common import PRELOADED_MODULES
        later = [*PRELOADED_MODULES, "api_schemas.study", "runout.study", "matplotlib", "cffi"]
        early = [m for m in later if m in sys.modules and m != "runout.writers.h5md"]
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
