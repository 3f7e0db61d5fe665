"""Command-line types shared by the config dataclasses tyro parses.

``PathOrURL``: a local path or an fsspec URL. A plain ``Path`` field would turn ``s3://b/x`` into
``s3:/b/x`` (``Path`` merges the ``//``); this one keeps a URL as its string and makes anything
else a ``Path``, so local paths reach the command exactly as a ``Path`` field gave them. The
URL's file system is checked where the command starts (``vamos_sim.outputs.location``), so a
missing package is a one-line error of the command, not of the parser.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from tyro.constructors import PrimitiveConstructorSpec

from vamos_sim._urls import is_url


def _parse(args: list[str]) -> Path | str:
    return args[0] if is_url(args[0]) else Path(args[0])


PathOrURL = Annotated[
    Path | str,
    PrimitiveConstructorSpec(
        nargs=1,
        metavar="PATH|URL",
        instance_from_str=_parse,
        is_instance=lambda x: isinstance(x, Path | str),
        str_from_instance=lambda x: [str(x)],
    ),
]
"""A local path (``Path``) or an fsspec URL (``str``: ``s3://bucket/x``, ``gs://...``)."""
