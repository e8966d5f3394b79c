"""Python source that makes usdanim's output transaction sleep mid-write, for the signal
tests: :data:`HOOK` as a ``sitecustomize.py`` on PYTHONPATH slows every process of a run
(worker processes included), :data:`MAIN` runs the CLI with it (``python -c MAIN ARGS``).
It prints ``STAGED`` when the first file is staged, then sleeps 30 s: a signal sent
after that line arrives mid-write."""

HOOK = """
import time
import usdanim.fileio as fileio
def slowed(real):
    def stage(self, path):
        staged = real(self, path)
        print("STAGED", flush=True)
        time.sleep(30)  # the signal arrives here, mid-write
        return staged
    return stage
fileio.Transaction.stage = slowed(fileio.Transaction.stage)
fileio.Transaction.stage_folder = slowed(fileio.Transaction.stage_folder)
"""

MAIN = (
    HOOK
    + """
import sys
from usdanim.cli import main
sys.exit(main(sys.argv[1:]))
"""
)


def start_staged(argv, hook_folder, *, pythonpath=(), staged: int = 2, cwd=None):
    """Start ``argv`` (a usdanim command line) with :data:`HOOK` as the
    ``sitecustomize.py`` of ``hook_folder`` (made here) first on PYTHONPATH, then
    ``pythonpath``; return the process once ``staged`` files are staged (all of its
    processes sleeping mid-write). Fails the test when they are not within 240 s."""
    import os
    import subprocess
    import time
    from pathlib import Path

    hook = Path(hook_folder)
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(HOOK)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(hook), *map(str, pythonpath)])}
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=cwd)  # fmt: skip
    seen = 0
    deadline = time.monotonic() + 240
    while seen < staged and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen += line.startswith("STAGED")
    assert seen == staged, proc.communicate()
    return proc
