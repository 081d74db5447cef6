"""`runout run` imports matplotlib in a thread from the run's first progress event on, not
before: the imports and the kernel load before the stepping hold the GIL, and only the
step loop gives it up (runout.cli_common.preload_plotting_once_stepping), and while it
imports the GIL's switch interval is shorter, then restored. In a fresh
interpreter, since the test process has imported matplotlib long ago."""

import subprocess
import sys
import textwrap


def test_the_plots_import_starts_at_the_first_event_and_events_still_reach_the_caller():
    code = textwrap.dedent("""
        import sys, threading
        from runout.cli_common import preload_plotting_once_stepping

        seen = []
        interval = sys.getswitchinterval()
        progress = preload_plotting_once_stepping(seen.append)
        assert "runout.writers.plots" not in sys.modules and "matplotlib" not in sys.modules
        assert threading.active_count() == 1
        progress("first")
        progress("second")
        for thread in threading.enumerate():
            if thread.name == "preload-plots":
                thread.join()
        assert seen == ["first", "second"], seen
        assert "runout.writers.plots" in sys.modules
        assert sys.getswitchinterval() == interval  # the import's shorter interval undone
        assert [t.name for t in threading.enumerate()] == ["MainThread"]

        quiet = preload_plotting_once_stepping(None)  # --quiet: no progress shown, still preloads
        quiet("event")
        print("ok")
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"
