"""Generate usdanim's codeless schema plugin from schemas/schema.usda.

    python tools/gen_schema.py [--out usdanim/usd/plugin] [--check]

Runs OpenUSD's own generator (``python -m pxr.Usd.usdGenSchema``, shipped in
usd-core; it needs jinja2, which is in usdanim's ``test`` extra) in a fresh
temporary folder, so no stale plugInfo.json is merged, then replaces the
``@PLUG_INFO_*@`` placeholders it leaves in plugInfo.json (left in, the schema
would register with no properties at all) and copies plugInfo.json and
generatedSchema.usda into ``--out``. ``--check`` compares instead of writing
and exits 1 when the committed files are out of date. The generated files are
committed, so users never need jinja2.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SCHEMA = REPO / "schemas" / "schema.usda"
PLUGIN_DIR = REPO / "usdanim" / "usd" / "plugin"
GENERATED = ("plugInfo.json", "generatedSchema.usda")


def fix_plug_info(text: str) -> str:
    """Resolve the generator's placeholders for a resource-only (codeless) plugin.

    A codeless plugin has no library, so the LibraryPath line is dropped; its
    Root and ResourcePath are the folder holding plugInfo.json.
    """
    lines = [ln for ln in text.splitlines(keepends=True) if "@PLUG_INFO_LIBRARY_PATH@" not in ln]
    out = "".join(lines)
    out = out.replace("@PLUG_INFO_RESOURCE_PATH@", ".").replace("@PLUG_INFO_ROOT@", ".")
    if "@PLUG_INFO_" in out:
        raise RuntimeError("plugInfo.json still has an @PLUG_INFO_...@ placeholder")
    return out


def generate(schema: Path = SCHEMA) -> dict[str, str]:
    """Run usdGenSchema on ``schema`` and return {file name: fixed text}."""
    with tempfile.TemporaryDirectory(prefix="usdanim-schema-") as tmp:
        result = subprocess.run(
            [sys.executable, "-m", "pxr.Usd.usdGenSchema", str(schema), tmp],
            capture_output=True,
            text=True,
        )
        if result.returncode != 0:
            raise RuntimeError("usdGenSchema failed:\n" + result.stdout + result.stderr)
        files = {name: (Path(tmp) / name).read_text() for name in GENERATED}
    files["plugInfo.json"] = fix_plug_info(files["plugInfo.json"])
    return files


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=PLUGIN_DIR)
    parser.add_argument("--schema", type=Path, default=SCHEMA)
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    try:
        files = generate(args.schema)
    except (RuntimeError, OSError) as exc:
        print(f"gen_schema: error: {exc}", file=sys.stderr)
        return 1
    stale = []
    for name, text in files.items():
        target = args.out / name
        if args.check:
            if not target.is_file() or target.read_text() != text:
                stale.append(name)
            continue
        args.out.mkdir(parents=True, exist_ok=True)
        target.write_text(text)
        print(f"wrote {target}")
    if stale:
        print("gen_schema: out of date: " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
