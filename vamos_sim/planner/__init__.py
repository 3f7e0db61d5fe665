"""The planner interface: location tokens, camera projection, candidate re-ranking, path metrics.

Public API::

    goal_prompt, encode_path, parse_paths, ParseResult   PaliGemma location tokens
    to_bin, from_bin, to_pixels, to_normalised           the binning convention

Nothing here imports ``transformers``: the PaliGemma adapter is imported on first use.
"""

from vamos_sim.planner.tokens import (
    HALF_BIN,
    N_BINS,
    ParseResult,
    encode_path,
    from_bin,
    goal_prompt,
    loc_token,
    parse_paths,
    to_bin,
    to_normalised,
    to_pixels,
)

__all__ = [
    "HALF_BIN",
    "N_BINS",
    "ParseResult",
    "encode_path",
    "from_bin",
    "goal_prompt",
    "loc_token",
    "parse_paths",
    "to_bin",
    "to_normalised",
    "to_pixels",
]
