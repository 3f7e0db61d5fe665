"""Files shipped inside the package, found with ``importlib.resources`` from any install.

What the code loads at run time ships as package data (``[tool.setuptools.package-data]`` in
``pyproject.toml``), so it works from a wheel as from the source tree:

- ``assets/``: the robot MJCF files (``vamos_sim/assets`` links to the repository's ``assets/``);
- ``terrain/presets/``: the terrain-set presets (links to ``terrains/``);
- ``policies/``: trained artefacts that ship with a release (locomotion policies, affordance
  models), one folder per artefact (``vamos_sim/policies`` links to ``policies/``). Everything
  in it ships except ``train_state/`` folders and temporary files.

In the source tree the links make ``vamos_sim/<name>`` the top-level folder, so a file added to
``assets/``, ``terrains/`` or ``policies/`` is found at once; in a wheel setuptools copies the
files. A new kind of shipped file needs a glob in ``package-data`` and nothing else.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from vamos_sim.errors import UserError

__all__ = ["asset", "policy", "resource"]


def resource(*parts: str, must_exist: bool = True) -> Path:
    """The shipped file or folder ``vamos_sim/<parts...>`` as a file-system path.

    Raises :class:`~vamos_sim.errors.UserError` (``must_exist``) naming the file and the fix
    when it is missing from this install.
    """
    root = resources.files("vamos_sim")
    target = root.joinpath(*parts)
    if not isinstance(target, Path):  # e.g. a zipped install: MuJoCo needs real files
        raise RuntimeError(
            f"vamos-sim is installed as {type(target).__name__}, not as files; install it "
            "unpacked (pip install vamos-sim, not a zipapp)"
        )
    if must_exist and not target.exists():
        raise UserError(
            f"{'/'.join(parts)!r} is not in this vamos-sim install ({target} is missing); "
            "reinstall vamos-sim, or give the file's path"
        )
    return target


def asset(name: str) -> Path:
    """A robot asset shipped in ``assets/`` (``asset("hound.xml")``)."""
    return resource("assets", name)


def policy(name: str) -> Path:
    """The folder of the shipped artefact ``name`` in ``policies/`` (a policy, a model)."""
    return resource("policies", name)
