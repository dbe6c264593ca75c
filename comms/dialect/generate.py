"""Regenerate ``comms/dialect/swarmlink.py`` from ``swarmlink.xml`` with pymavlink's mavgen.

Reproducible: the included ``common.xml`` (and what it includes) is taken from
the pinned pymavlink wheel, so the same pymavlink version always generates the
same module. Run ``make dialect`` (or ``python -m comms.dialect.generate``).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import pymavlink
from pymavlink.generator import mavgen

HERE = Path(__file__).resolve().parent
XML = HERE / "swarmlink.xml"
OUTPUT = HERE / "swarmlink.py"
INCLUDES = ("common.xml", "standard.xml", "minimal.xml")


def generate(output: Path = OUTPUT) -> Path:
    """Generate the Python 3 MAVLink v2 module for the project dialect into ``output``."""
    definitions = Path(pymavlink.__file__).resolve().parent / "dialects" / "v20"
    with tempfile.TemporaryDirectory() as tmp:
        tmpdir = Path(tmp)
        for name in INCLUDES:
            shutil.copy(definitions / name, tmpdir / name)
        shutil.copy(XML, tmpdir / XML.name)
        opts = mavgen.Opts(
            output=str(tmpdir / "swarmlink"),
            wire_protocol="2.0",
            language="Python3",
            validate=True,
        )
        if not mavgen.mavgen(opts, [str(tmpdir / XML.name)]):
            raise RuntimeError(f"mavgen failed on {XML}")
        shutil.copy(tmpdir / "swarmlink.py", output)
    return output


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=OUTPUT)
    args = parser.parse_args(argv)
    print(f"wrote {generate(args.output)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
