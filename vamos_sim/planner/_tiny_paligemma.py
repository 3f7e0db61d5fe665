"""A tiny, randomly initialised PaliGemma 2 checkpoint, written locally (for tests and demos).

It has the real architecture (a SigLIP vision tower, a linear projector and a Gemma 2 decoder
with the prefix-LM mask) at toy sizes, and a Gemma tokenizer built from scratch: the five
special tokens, the 256 byte-fallback tokens ``<0x00>`` .. ``<0xFF>`` (so any text encodes) and
the space marker ``▁``; the ``PaliGemmaProcessor`` then adds ``<image>`` and PaliGemma's extra
tokens, ``<loc0000>`` .. ``<loc1023>`` and ``<seg000>`` .. ``<seg127>``, as the released
tokenizer has them. Nothing is downloaded. Its outputs are random until it is trained.

Needs the ``[vlm]`` extra (``pip install -e '.[vlm]'``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vamos_sim.planner.paligemma import _import_vlm


@dataclass(frozen=True, kw_only=True)
class TinyPaliGemmaConfig:
    """Sizes of the toy model (the real PaliGemma 2 3B: 224 px, patch 14, width 2304)."""

    image_size: int = 28
    """Input resolution, pixels (square); (image_size / patch_size)^2 image tokens."""
    patch_size: int = 14
    """SigLIP patch size, pixels (PaliGemma: 14)."""
    hidden_size: int = 32
    """Width of the vision tower and of the decoder."""
    intermediate_size: int = 64
    """MLP width of both towers."""
    num_layers: int = 1
    """Layers of each tower."""
    num_heads: int = 2
    """Attention heads (the decoder has one key/value head, as Gemma 2 2B has 4 for 8)."""
    seed: int = 0
    """Seed of the random initialisation (torch.manual_seed inside a forked RNG state)."""


def write_tiny_paligemma(directory: str | Path, cfg: TinyPaliGemmaConfig | None = None) -> Path:
    """Write a tiny random PaliGemma 2 (model, tokenizer, processor) to ``directory``.

    The directory then loads with ``PaliGemmaPlanner.from_pretrained(directory)``, with
    ``AutoProcessor`` and ``PaliGemmaForConditionalGeneration``. Same ``cfg`` -> bit-identical
    weights. Returns the directory.
    """
    import torch

    cfg = cfg or TinyPaliGemmaConfig()
    if cfg.image_size % cfg.patch_size:
        raise ValueError(
            f"image_size {cfg.image_size} must be a multiple of patch_size {cfg.patch_size}."
        )
    tf = _import_vlm("transformers")
    siglip_pil = _import_vlm("transformers.models.siglip.image_processing_pil_siglip")

    specials = ["<pad>", "<eos>", "<bos>", "<unk>", "<mask>"]  # GemmaTokenizer's default ids
    vocab = {t: i for i, t in enumerate(specials)}
    for b in range(256):
        vocab[f"<0x{b:02X}>"] = len(vocab)
    vocab["▁"] = len(vocab)
    tokenizer = tf.GemmaTokenizer(vocab=vocab, merges=[])
    image_processor = siglip_pil.SiglipImageProcessorPil(
        size={"height": cfg.image_size, "width": cfg.image_size}
    )
    n_image_tokens = (cfg.image_size // cfg.patch_size) ** 2
    image_processor.image_seq_length = n_image_tokens
    processor = tf.PaliGemmaProcessor(image_processor=image_processor, tokenizer=tokenizer)
    vocab_size = len(processor.tokenizer)

    text = tf.Gemma2Config(
        vocab_size=vocab_size,
        hidden_size=cfg.hidden_size,
        intermediate_size=cfg.intermediate_size,
        num_hidden_layers=cfg.num_layers,
        num_attention_heads=cfg.num_heads,
        num_key_value_heads=1,
        head_dim=cfg.hidden_size // cfg.num_heads,
        max_position_embeddings=256,
        pad_token_id=processor.tokenizer.pad_token_id,
        eos_token_id=processor.tokenizer.eos_token_id,
        bos_token_id=processor.tokenizer.bos_token_id,
    )
    vision = tf.SiglipVisionConfig(
        hidden_size=cfg.hidden_size,
        intermediate_size=cfg.intermediate_size,
        num_hidden_layers=cfg.num_layers,
        num_attention_heads=cfg.num_heads,
        image_size=cfg.image_size,
        patch_size=cfg.patch_size,
        vision_use_head=False,
    )
    config = tf.PaliGemmaConfig(
        text_config=text.to_dict(),
        vision_config=vision.to_dict(),
        image_token_index=processor.image_token_id,
        vocab_size=vocab_size,
        projection_dim=cfg.hidden_size,
        hidden_size=cfg.hidden_size,
    )
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        model = tf.PaliGemmaForConditionalGeneration(config)
    out = Path(directory)
    model.save_pretrained(out)
    processor.save_pretrained(out)
    return out
