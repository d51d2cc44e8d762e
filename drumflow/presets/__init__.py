"""The simulation presets as commented TOML files: ``drumflow config --preset paper > my.toml``.

``paper.toml`` and ``quick.toml`` in this folder are :func:`render` of the
presets of :mod:`drumflow.sim.config` (every key, its unit, meaning and
allowed range, from the table of the keys in :mod:`drumflow.sim._config_table`);
``tests/cli/test_config.py`` checks that they are current and load back to
exactly the preset.  After changing a preset or a key, rewrite them with
``python -m drumflow.presets``.
"""

from __future__ import annotations

import sys
from dataclasses import fields
from importlib import resources

from ..sim._config_table import CONFIG_KEYS, SECTIONS

__all__ = ["KEYS", "SECTIONS", "render", "shipped", "names"]

# What each section and key means, with the allowed range that drumflow.sim.config enforces: both
# written from the one table of the keys (drumflow.sim._config_table)
KEYS = {name: key.comment() for name, key in CONFIG_KEYS.items()}


def names() -> list[str]:
    """The shipped presets."""
    from ..sim.config import PRESETS

    return sorted(PRESETS)


def _value(v) -> str:
    from ..sim.config import toml_value

    return toml_value(v)


def render(cfg, preset: str) -> str:
    """The full configuration ``cfg`` as commented TOML; ``preset`` names the preset it starts from."""
    out = [
        f'# drumflow simulation configuration: every key, starting from the "{preset}" preset.',
        "# SI units. Load it with `drumflow simulate --config FILE` (or sweep, reproduce); the preset named",
        "# below fills any key left out. `drumflow config --preset NAME` prints this file for a preset.",
        f'preset = "{preset}"',
        "",
    ]
    for key in ("gravity", "seed"):
        out += [f"# {KEYS[key]}", f"{key} = {_value(getattr(cfg, key))}"]
    for section in SECTIONS:
        out += ["", f"# {SECTIONS[section]}", f"[{section}]"]
        part = getattr(cfg, section)
        for f in fields(part):
            out += [f"# {KEYS[f'{section}.{f.name}']}", f"{f.name} = {_value(getattr(part, f.name))}"]
        if section == "beads":  # derived, so shown commented out: uncommenting it needs count removed
            out += [f"# {KEYS['beads.fill']}", f"# fill = {cfg.fill:.5f}"]
    return "\n".join(out) + "\n"


def shipped(name: str) -> str:
    """The text of the shipped ``<name>.toml``."""
    from ..sim.config import preset

    preset(name)  # refuses an unknown name with the allowed ones
    return resources.files(__package__).joinpath(f"{name}.toml").read_text(encoding="utf-8")


def main(argv=None) -> int:
    """Rewrite the shipped TOML files from the presets (``--check``: only report stale ones)."""
    from pathlib import Path

    from ..sim.config import preset

    argv = sys.argv[1:] if argv is None else argv
    here = Path(__file__).parent
    stale = []
    for name in names():
        text = render(preset(name), name)
        path = here / f"{name}.toml"
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            stale.append(path)
            if "--check" not in argv:
                path.write_text(text, encoding="utf-8")
    for path in stale:
        print(("stale: " if "--check" in argv else "wrote ") + str(path))
    return 1 if stale and "--check" in argv else 0


if __name__ == "__main__":
    sys.exit(main())
