"""Build the built-in template once and write its two committed forms.

Usage::

    python tools/make_sample_template.py             # samples/template.usda + the package data
    python tools/make_sample_template.py out.usda    # only the stage, somewhere else

Writes ``samples/template.usda`` (the built-in template at its default 10k
vertices, as ``usdanim template -o`` writes it) and
``usdanim/template/builtin_10000.npz`` (its arrays and the builder's
fingerprint, read by :mod:`usdanim.template.shipped` so that no fit rebuilds
it). Deterministic (same bytes every run on one machine);
``tests/test_template_builtin.py`` checks that a fresh build matches the package
data (the weights within the rounding of their sparse solve, which differs
between CPUs) and ``tests/test_template_cli.py``
that ``usdanim template -o`` writes the committed sample. Run it after any change
to the builder (:data:`usdanim.template.shipped.BUILDER_MODULES`).
"""

from __future__ import annotations

import sys
from pathlib import Path

from usdanim.template.builtin import DEFAULT_VERTICES, builtin_template
from usdanim.template.shipped import DATA_FILE, write_data
from usdanim.usd.template_io import write_template_stage

SAMPLE = Path(__file__).resolve().parent.parent / "samples" / "template.usda"


def main(argv: list[str]) -> int:
    template = builtin_template(DEFAULT_VERTICES)
    out = Path(argv[0]) if argv else SAMPLE
    write_template_stage(template, out)
    print(f"wrote {out}")
    if not argv:
        print(f"wrote {write_data(template, DATA_FILE)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
