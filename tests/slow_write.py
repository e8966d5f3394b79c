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
