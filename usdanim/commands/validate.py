"""``usdanim validate``: OpenUSD's validators plus ours, one line per finding."""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import tempfile

from usdanim.commands._types import nonempty_path

NAME = "validate"
HELP = "check USD files with every OpenUSD validator plus usdanim's UsdSkel and record checks"
EXAMPLES = """\
  usdanim validate walk.usda
  usdanim validate character.usdz walk.usda --strict

Runs every validator of pxr.UsdValidation (stage metadata, composition,
missing references, UsdSkel/UsdShade/UsdGeom rules, usdz packaging ...) and
ours: skeleton topology and transform counts, SkelAnimations with
translations, rotations and scales on the same time samples, skinning
influences (elementSize x points values, indices in range, weights summing
to 1), a bound Skeleton with bindTransforms, asset paths that resolve, and the
fitting record on /Character/Fit (UsdanimPictureAPI, UsdanimFitAPI).

One line per finding:  FILE: SEVERITY: PRIM: MESSAGE [CHECK]
Exit status: 0 no errors, 1 an error (or a warning with --strict) or a file
that cannot be opened, 2 usage. Info findings show with -v."""

log = logging.getLogger("usdanim.commands.validate")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "inputs", nargs="+", type=nonempty_path, metavar="FILE", help="USD files to check"
    )
    parser.add_argument("--strict", action="store_true", help="warnings count as failures (exit 1)")


@contextlib.contextmanager
def _openusd_diagnostics_to_log():
    """Send what OpenUSD's C++ code prints on stderr (TF_WARN) to the log.

    Its warnings repeat the findings in another form, so they are shown only
    with -v; the findings are the command's output.
    """
    sys.stderr.flush()
    with tempfile.TemporaryFile(mode="w+b") as sink:
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", "replace")
            seen = set()
            for line in text.splitlines():
                line = line.strip()
                if line and line not in seen:
                    seen.add(line)
                    log.info("OpenUSD: %s", line)


def run(args: argparse.Namespace) -> int:
    from usdanim.errors import InputError
    from usdanim.usd.validate import site_prim, validate_file

    counts = {"error": 0, "warning": 0, "info": 0}
    show = {"error", "warning"} | ({"info"} if args.verbose else set())
    failed_open = 0
    for path in args.inputs:
        try:
            with _openusd_diagnostics_to_log():
                findings = validate_file(path)
        except InputError as exc:
            failed_open += 1
            print(f"{path}: error: /: {exc.message}")
            continue
        for finding in findings:
            counts[finding.severity] = counts.get(finding.severity, 0) + 1
            if finding.severity not in show:
                continue
            prim = site_prim(finding.sites[0]) if finding.sites else "/"
            print(f"{path}: {finding.severity}: {prim}: {finding.message} [{finding.check}]")
    errors = counts["error"] + failed_open
    if not args.quiet:
        print(
            f"checked {len(args.inputs)} file(s): {errors} error(s), "
            f"{counts['warning']} warning(s)",
            file=sys.stderr,
        )
    if errors or (args.strict and counts["warning"]):
        return 1
    return 0
