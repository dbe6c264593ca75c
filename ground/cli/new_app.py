"""``swarmlink new-app DIR``: an installable package with one onboard app, from the template
in `ground.cli.app_template` (the app, its pytest, its pyproject with the entry point).

    swarmlink new-app my-steer                  # writes my-steer/
    .venv/bin/pip install -e my-steer           # the app is found by its name, my_steer
    swarmlink run acda_pair --set onboard.antenna_controller=my_steer
    (cd my-steer && ../.venv/bin/python -m pytest)
"""

from __future__ import annotations

import keyword
import re
from importlib import resources
from pathlib import Path

from ground.cli.inputs import EXIT_OK, BadInput, output_folder

SLOTS = ("antenna_controller",)  # the slots the template has an app for


def cmd_new_app(args) -> int:
    package = args.name or re.sub(r"\W", "_", Path(args.dir).resolve().name).strip("_").lower()
    if not package.isidentifier() or keyword.iskeyword(package) or not package.isascii():
        raise BadInput(f"--name: expected a Python package name (ASCII letters, digits, "
                       f"'_'), found {package!r}")
    if args.slot not in SLOTS:
        raise BadInput(f"--slot: expected {', '.join(SLOTS)} (the template's app), found "
                       f"{args.slot!r}")
    out = output_folder(args.dir, option="DIR")
    template = resources.files("ground.cli.app_template")

    def fill(text: str) -> str:
        return text.replace("__PACKAGE__", package).replace("__APP__", package)

    (out / package).mkdir()
    (out / "tests").mkdir()
    files = {
        out / "pyproject.toml": fill(template.joinpath("pyproject.toml.in").read_text()),
        out / package / "__init__.py": f'"""{package}: a swarmlink onboard app."""\n',
        out / package / "steer.py": template.joinpath("steer.py").read_text(),
        out / "tests" / "test_steer.py": fill(template.joinpath("test_steer.py").read_text()),
        out / "README.md": README.format(package=package),
    }
    for path, text in files.items():
        path.write_text(text)
        print(path)
    return EXIT_OK


README = """# {package}

A swarmlink onboard app (`antenna_controller`): `{package}/steer.py`, written against
`controllers.apps` (what an app receives each tick and returns). Install it into the
venv swarmlink runs in, and it is found by its name:

    pip install -e .
    swarmlink check acda_pair --set onboard.antenna_controller={package}
    swarmlink run acda_pair --set onboard.antenna_controller={package}
    swarmlink batch acda_pair --runs 20 --set onboard.antenna_controller={package},gps_align

Its parameters (`SteerToStrongest.Params`) go in the scenario:

    [onboard.params.{package}]
    probe_deg = 5.0

`python -m pytest` (in this folder) flies it against gps_align with swarmlink's `swarm`
fixture.
"""
