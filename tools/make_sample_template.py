"""Write samples/template.usda: the built-in template at its default 10k vertices.

Usage::

    python tools/make_sample_template.py                 # writes samples/template.usda
    python tools/make_sample_template.py out.usda        # somewhere else

Deterministic (same bytes every run); tests/test_template_cli.py checks that
``usdanim template -o`` writes the same bytes as the committed sample.
"""

from __future__ import annotations

import sys
from pathlib import Path

from usdanim.template.builtin import DEFAULT_VERTICES, builtin_template
from usdanim.usd.template_io import write_template_stage

SAMPLE = Path(__file__).resolve().parent.parent / "samples" / "template.usda"


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else SAMPLE
    write_template_stage(builtin_template(DEFAULT_VERTICES), out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
