"""PaliGemma 2 planner adapter: image + goal pixel -> K sampled candidate paths.

The high-level planner of VAMOS is a PaliGemma 2 (3B, 224 px) fine-tuned with LoRA to answer
``Navigate to x=<locXXXX>, y=<locYYYY>`` with a path of ``k = 5`` points as location tokens
(section "High-Level VLM Planners", appendix "Dataset Preparation"). At deployment it is sampled
K times (appendix "VLM Sampling": ``temperature`` 0.1 for navigation, 1.0 for the obstacle
experiments, 0.3 for the embodiment experiments; ``num_beams = 1``; no top-k, no top-p) and the
candidates are re-ranked by the robot's affordance model.

This module needs the optional ``[vlm]`` extra (``pip install -e '.[vlm]'``: transformers,
peft, pillow). ``transformers`` and ``peft`` are imported only when a planner is loaded, never
at import time, and only local checkpoints are read (``local_files_only=True``): nothing is
downloaded.

Use::

    from vamos_sim.planner.paligemma import PaliGemmaPlanner

    planner = PaliGemmaPlanner.from_pretrained("ckpt/pg2-3b-224", adapter_dir="ckpt/lora")
    result = planner.plan(image, (u, v), num_samples=10, temperature="navigation", seed=0)
    result.pixel_paths      # candidate paths, (5, 2) pixels each, for camera.unproject_to_ground

Pixel coordinates follow :mod:`vamos_sim.planner.tokens`: continuous, (0, 0) at the top-left
corner of the image, u to the right, v down; normalised = pixels / (width, height).
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType, ModuleType
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vamos_sim.planner.tokens import (
    N_BINS,
    ParseResult,
    goal_prompt,
    loc_token,
    parse_paths,
    to_normalised,
    to_pixels,
)

if TYPE_CHECKING:
    import torch
    from PIL.Image import Image

logger = logging.getLogger(__name__)

TEMPERATURE_PRESETS: Mapping[str, float] = MappingProxyType(
    {"navigation": 0.1, "obstacle": 1.0, "embodiment": 0.3}
)
"""Sampling temperatures of the paper (appendix "VLM Sampling"), by experiment."""

PATH_POINTS = 5
"""Points per predicted path, the paper's ``k = 5``."""

DEFAULT_NUM_SAMPLES = 10
"""Candidates per query: the paper's cross-embodiment figure shows 10 VLM candidates."""

DEFAULT_MAX_NEW_TOKENS = 24
"""Generated-token budget per sample: ``2 k = 10`` location tokens and an end-of-sequence token,
with room for a model that runs on (``parse_paths`` splits and reports the excess)."""

_INSTALL_HINT = "pip install -e '.[vlm]'"

GoalUnits = Literal["pixel", "normalised"]
"""How :meth:`PaliGemmaPlanner.plan` reads the goal: image pixels (u, v) or fractions (x, y)."""


def _import_vlm(name: str) -> ModuleType:
    """Import one of the ``[vlm]`` extra's packages, or say how to install it."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        raise ImportError(
            f"The PaliGemma planner needs the optional '{name}' package, which is not "
            f"installed; install the [vlm] extra: {_INSTALL_HINT}"
        ) from exc


def resolve_temperature(temperature: float | str) -> float:
    """A temperature (> 0) or a preset name from :data:`TEMPERATURE_PRESETS` -> the value."""
    if isinstance(temperature, str):
        if temperature not in TEMPERATURE_PRESETS:
            raise ValueError(
                f"unknown temperature preset {temperature!r}; use one of "
                f"{sorted(TEMPERATURE_PRESETS)} or a positive number."
            )
        return TEMPERATURE_PRESETS[temperature]
    t = float(temperature)
    if not (math.isfinite(t) and t > 0.0):
        raise ValueError(
            f"temperature must be a finite number > 0, got {temperature!r}; greedy decoding is "
            "not the paper's setting (use a small temperature such as 0.1 instead)."
        )
    return t


def sampling_kwargs(
    *, temperature: float | str, num_samples: int, max_new_tokens: int
) -> dict[str, Any]:
    """The ``generate`` keyword arguments of the paper's sampling (appendix "VLM Sampling").

    Multinomial sampling (``do_sample=True``, ``num_beams=1``) at ``temperature`` with top-k and
    top-p disabled: ``top_k=0`` (transformers would otherwise fill in its default of 50) and
    ``top_p=1.0``. ``num_samples`` candidates come back from one batched call
    (``num_return_sequences``), each at most ``max_new_tokens`` long.
    """
    if int(num_samples) != num_samples or num_samples < 1:
        raise ValueError(f"num_samples must be a positive integer, got {num_samples!r}.")
    if int(max_new_tokens) != max_new_tokens or max_new_tokens < 1:
        raise ValueError(
            f"max_new_tokens must be a positive integer, got {max_new_tokens!r}; a path of "
            f"{PATH_POINTS} points needs {2 * PATH_POINTS + 1} tokens with its end token."
        )
    return {
        "do_sample": True,
        "temperature": resolve_temperature(temperature),
        "num_beams": 1,
        "top_k": 0,
        "top_p": 1.0,
        "num_return_sequences": int(num_samples),
        "max_new_tokens": int(max_new_tokens),
    }


@dataclass(frozen=True, kw_only=True)
class PlanResult:
    """K sampled candidates for one (image, goal) query, decoded."""

    prompt: str
    """The text prompt given to the model (without the image tokens), from ``goal_prompt``."""
    texts: tuple[str, ...]
    """(K,) generated continuations, decoded up to (not including) the end-of-sequence token."""
    parses: tuple[ParseResult, ...]
    """(K,) what :func:`~vamos_sim.planner.tokens.parse_paths` found in each text, with drops."""
    paths: tuple[NDArray[np.float64], ...]
    """Every parsed path, in sample order: (k_i, 2) normalised (x, y) image coordinates."""
    pixel_paths: tuple[NDArray[np.float64], ...]
    """The same paths in pixels (u, v) of the input image: (k_i, 2), ``paths * (width, height)``."""
    sample_index: tuple[int, ...]
    """For each path, the sample (index into ``texts``) it was parsed from."""
    image_size: tuple[int, int]
    """(width, height) of the input image, pixels."""
    temperature: float
    """The sampling temperature used."""
    seed: int | None
    """The seed of the sampling, or None when the global torch generator was used."""

    @property
    def num_samples(self) -> int:
        """K, the number of samples drawn."""
        return len(self.texts)

    @property
    def num_dropped(self) -> int:
        """Fragments of the K texts that did not become (part of) a path, all samples together."""
        return sum(len(p.dropped) for p in self.parses)


def _to_pil(image: Image | ArrayLike) -> Image:
    """A PIL image or an (H, W, 3) uint8 array -> an RGB PIL image."""
    pil = _import_vlm("PIL.Image")
    if isinstance(image, pil.Image):
        return image.convert("RGB")
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8 or 0 in a.shape:
        raise ValueError(
            f"image must be a PIL image or an (H, W, 3) uint8 RGB array, got shape {a.shape} "
            f"dtype {a.dtype}; convert with (np.clip(img, 0, 1) * 255).astype(np.uint8)."
        )
    return pil.fromarray(a)


def _goal_xy(goal: ArrayLike, units: GoalUnits, width: int, height: int) -> tuple[float, float]:
    """The goal as normalised (x, y), checked to lie in the image."""
    g = np.asarray(goal, dtype=np.float64)
    if g.shape != (2,) or not np.all(np.isfinite(g)):
        raise ValueError(f"goal must be two finite numbers (u, v) or (x, y), got {goal!r}.")
    if units == "pixel":
        xy = to_normalised(g, width, height)
    elif units == "normalised":
        xy = g
    else:
        raise ValueError(f"goal_units must be 'pixel' or 'normalised', got {units!r}.")
    if np.any(xy < 0.0) or np.any(xy > 1.0):
        raise ValueError(
            f"goal {tuple(g)} ({units}) lies outside the {width} x {height} image; the planner "
            "needs the goal in view (the paper rotates the robot in place until it is)."
        )
    return float(xy[0]), float(xy[1])


@contextlib.contextmanager
def _seeded(seed: int | None, device: torch.device) -> Iterator[None]:
    """Run the body with torch's generators seeded, restoring their state afterwards."""
    if seed is None:
        yield
        return
    import torch

    devices = [device.index or 0] if device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(int(seed))
        yield


def _resolve_dtype(dtype: torch.dtype | str | None, device: torch.device) -> torch.dtype:
    import torch

    if dtype is None:
        # The paper trains and serves in bfloat16; CPU matmuls in bfloat16 are slow and lossy.
        return torch.bfloat16 if device.type == "cuda" else torch.float32
    if isinstance(dtype, torch.dtype):
        return dtype
    resolved = getattr(torch, str(dtype), None)
    if not isinstance(resolved, torch.dtype) or not resolved.is_floating_point:
        raise ValueError(
            f"dtype must be a torch floating dtype or its name ('float32', 'bfloat16', "
            f"'float16'), got {dtype!r}."
        )
    return resolved


def _check_dir(path: str | Path, what: str, required: tuple[str, ...]) -> Path:
    p = Path(path).expanduser()
    if not p.is_dir():
        raise FileNotFoundError(
            f"{what} directory {str(p)!r} does not exist; pass a local directory (models are "
            "never downloaded: fetch the checkpoint yourself, e.g. with `hf download`)."
        )
    missing = [name for name in required if not (p / name).is_file()]
    if missing:
        raise FileNotFoundError(
            f"{what} directory {str(p)!r} lacks {missing}; it must be a save_pretrained() "
            "directory."
        )
    return p


class PaliGemmaPlanner:
    """A PaliGemma (2) model and its processor, sampled with the paper's settings.

    Build it with :meth:`from_pretrained` (a local checkpoint directory, optionally with a LoRA
    adapter), or directly from an already loaded ``PaliGemmaForConditionalGeneration`` and
    ``PaliGemmaProcessor``.
    """

    def __init__(self, model: Any, processor: Any, *, path_points: int = PATH_POINTS) -> None:
        """model: a PaliGemmaForConditionalGeneration (or a peft model around one), in eval
        mode on its device. processor: the matching PaliGemmaProcessor. path_points: points per
        path expected by the decoder (paper: 5)."""
        if path_points < 1:
            raise ValueError(f"path_points must be >= 1, got {path_points!r}.")
        self.model = model
        self.processor = processor
        self.path_points = int(path_points)
        self._check_compatible()

    @classmethod
    def from_pretrained(
        cls,
        checkpoint_dir: str | Path,
        *,
        adapter_dir: str | Path | None = None,
        device: str | torch.device = "cpu",
        dtype: torch.dtype | str | None = None,
        merge_adapter: bool = True,
        path_points: int = PATH_POINTS,
    ) -> PaliGemmaPlanner:
        """Load a local PaliGemma 2 checkpoint (model + processor), optionally with a LoRA adapter.

        checkpoint_dir: a ``save_pretrained`` directory holding ``config.json``, the weights and
        the processor files (tokenizer + image processor). adapter_dir: a peft ``save_pretrained``
        directory (``adapter_config.json``) for this base model, or None. device: torch device.
        dtype: weights' dtype; None gives bfloat16 on CUDA (the paper's precision) and float32 on
        the CPU. merge_adapter: fold the LoRA weights into the base weights (faster sampling;
        the outputs are the same up to rounding). Only local files are read.
        """
        import torch

        ckpt = _check_dir(checkpoint_dir, "PaliGemma checkpoint", ("config.json",))
        adapter = (
            None
            if adapter_dir is None
            else _check_dir(adapter_dir, "LoRA adapter", ("adapter_config.json",))
        )
        transformers = _import_vlm("transformers")
        dev = torch.device(device)
        torch_dtype = _resolve_dtype(dtype, dev)
        processor = transformers.AutoProcessor.from_pretrained(ckpt, local_files_only=True)
        model = transformers.PaliGemmaForConditionalGeneration.from_pretrained(
            ckpt, local_files_only=True, dtype=torch_dtype
        )
        # The sampling settings are the planner's, not the checkpoint's: a generation_config.json
        # with, say, top_k or a repetition penalty must not leak into the paper's sampling.
        # (Set on the base model: a peft wrapper's generate reads the base model's config.)
        tok = processor.tokenizer
        model.generation_config = transformers.GenerationConfig(
            bos_token_id=tok.bos_token_id,
            eos_token_id=tok.eos_token_id,
            pad_token_id=tok.pad_token_id,
        )
        if adapter is not None:
            peft = _import_vlm("peft")
            try:
                # "error": an adapter whose keys do not match would otherwise load half-applied,
                # with only a warning. Adapters saved under transformers 4 (other module paths)
                # are renamed by peft's transformers-5 conversion and load fine.
                model = peft.PeftModel.from_pretrained(
                    model, adapter, is_trainable=False, strict_adapter_check="error"
                )
            except RuntimeError as exc:
                raise ValueError(
                    f"LoRA adapter {str(adapter)!r} does not fit the checkpoint {str(ckpt)!r}: "
                    f"{str(exc)[:400]}; use the adapter trained on this base model."
                ) from exc
            if merge_adapter:
                model = model.merge_and_unload()
            logger.info("loaded LoRA adapter %s (merged=%s)", adapter, merge_adapter)
        model.to(dev)
        model.eval()
        logger.info("loaded PaliGemma checkpoint %s on %s (%s)", ckpt, dev, torch_dtype)
        return cls(model, processor, path_points=path_points)

    @property
    def device(self) -> torch.device:
        """The device of the model's weights."""
        return next(self.model.parameters()).device

    def _check_compatible(self) -> None:
        """The processor and the model must agree on the image tokens and the vocabulary."""
        config = self.model.config
        tok = self.processor.tokenizer
        if self.processor.image_token_id != config.image_token_id:
            raise ValueError(
                f"processor image token id {self.processor.image_token_id} != model "
                f"image_token_id {config.image_token_id}; load both from the same checkpoint."
            )
        n_image = getattr(config.text_config, "num_image_tokens", None)
        if n_image is not None and self.processor.image_seq_length != n_image:
            raise ValueError(
                f"processor image_seq_length {self.processor.image_seq_length} != model "
                f"num_image_tokens {n_image}; load both from the same checkpoint."
            )
        last = tok.convert_tokens_to_ids(loc_token(N_BINS - 1))
        vocab = config.text_config.vocab_size
        if last is None or last == tok.unk_token_id or last >= vocab:
            raise ValueError(
                f"the tokenizer maps {loc_token(N_BINS - 1)} to id {last}, which the model "
                f"(vocab_size {vocab}) cannot emit; use the PaliGemma tokenizer of this model."
            )
        if tok.eos_token_id is None:
            raise ValueError("the tokenizer has no eos token; use the PaliGemma tokenizer.")

    def plan(
        self,
        image: Image | ArrayLike,
        goal: ArrayLike,
        *,
        goal_units: GoalUnits = "pixel",
        preference: str | None = None,
        num_samples: int = DEFAULT_NUM_SAMPLES,
        temperature: float | str = "navigation",
        max_new_tokens: int = DEFAULT_MAX_NEW_TOKENS,
        seed: int | None = None,
    ) -> PlanResult:
        """Sample ``num_samples`` candidate paths to ``goal`` and decode them.

        image: PIL image or (H, W, 3) uint8 RGB array (any size; the processor resizes it to the
        model's resolution, which maps normalised coordinates to themselves). goal: (u, v)
        pixels of ``image`` (``goal_units="pixel"``) or normalised (x, y) in [0, 1]. preference:
        optional instruction appended to the prompt. temperature: > 0, or a preset name of
        :data:`TEMPERATURE_PRESETS`. seed: an int makes the samples reproducible (torch's
        generators are seeded inside a forked RNG state, so the caller's state is untouched):
        the same (model, image, goal, seed, num_samples, device) gives the same texts, since the
        K samples are drawn as one batch; None samples from the global generator.
        Malformed model output is not an error: it is reported in ``PlanResult.parses``.
        """
        import torch

        kwargs = sampling_kwargs(
            temperature=temperature, num_samples=num_samples, max_new_tokens=max_new_tokens
        )
        pil = _to_pil(image)
        width, height = pil.size
        x, y = _goal_xy(goal, goal_units, width, height)
        prompt = goal_prompt(x, y, preference)

        device = self.device
        inputs = self.processor(
            images=pil, text=self.processor.image_token + prompt, return_tensors="pt"
        )
        inputs.pop("labels", None)  # training targets the processor adds; not model inputs
        dtype = next(self.model.parameters()).dtype
        model_inputs = {
            k: (v.to(device, dtype) if k == "pixel_values" else v.to(device))
            for k, v in inputs.items()
        }
        prompt_len = model_inputs["input_ids"].shape[1]
        with _seeded(seed, device), torch.inference_mode():
            out = self.model.generate(**model_inputs, **kwargs)
        texts = tuple(self._decode(row) for row in out[:, prompt_len:].tolist())

        parses = tuple(parse_paths(t, k=self.path_points) for t in texts)
        paths: list[NDArray[np.float64]] = []
        index: list[int] = []
        for i, parsed in enumerate(parses):
            paths.extend(parsed.paths)
            index.extend([i] * len(parsed.paths))
        return PlanResult(
            prompt=prompt,
            texts=texts,
            parses=parses,
            paths=tuple(paths),
            pixel_paths=tuple(to_pixels(p, width, height) for p in paths),
            sample_index=tuple(index),
            image_size=(width, height),
            temperature=float(kwargs["temperature"]),
            seed=seed,
        )

    def _decode(self, ids: list[int]) -> str:
        """Generated ids -> text, cut at the first end (eos) or padding token.

        Special tokens are kept (``skip_special_tokens=False``) so that location tokens survive
        whatever the tokenizer marks as special; what is not a path is reported by the parser.
        """
        tok = self.processor.tokenizer
        stops = {tok.eos_token_id, tok.pad_token_id} - {None}
        for n, token in enumerate(ids):
            if token in stops:
                ids = ids[:n]
                break
        return str(tok.decode(ids, skip_special_tokens=False))
