"""The PaliGemma planner adapter, run whole on a tiny random PaliGemma 2 written to tmp_path.

Nothing is downloaded: the checkpoint (Gemma 2 decoder, SigLIP tower, a Gemma tokenizer built
from scratch with the 1024 location tokens) comes from ``write_tiny_paligemma``. To check the
decoding end to end, the tiny model is first taught one path by a few dozen Adam steps, and a
LoRA adapter on top of it is taught another.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import peft
import pytest
import torch
import transformers

from vamos_sim.planner._tiny_paligemma import TinyPaliGemmaConfig, write_tiny_paligemma
from vamos_sim.planner.paligemma import (
    TEMPERATURE_PRESETS,
    PaliGemmaPlanner,
    resolve_temperature,
    sampling_kwargs,
)
from vamos_sim.planner.tokens import HALF_BIN, encode_path, parse_paths

WIDTH, HEIGHT = 60, 40
GOAL_PX = (45.0, 10.0)  # -> x = 0.75, y = 0.25 -> <loc0768>, <loc0256>
PATH_A = np.array([[0.50, 0.95], [0.52, 0.80], [0.58, 0.60], [0.66, 0.42], [0.75, 0.25]])
# LoRA leaves the (tied) token embeddings alone, and only PATH_A's tokens were trained as outputs
# of the tiny base model, so the adapter's path reuses them in another order (x1 <-> x3).
PATH_B = np.array([[0.50, 0.95], [0.66, 0.80], [0.58, 0.60], [0.52, 0.42], [0.75, 0.25]])
LORA_TARGETS = ["q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj", "down_proj"]


def _image() -> np.ndarray:
    return (np.random.default_rng(0).random((HEIGHT, WIDTH, 3)) * 255).astype(np.uint8)


def _teach(model: Any, processor: Any, target: str, *, steps: int, lr: float) -> float:
    """Fit model (its trainable parameters) to answer the planner prompt with ``target``."""
    prompt = "Navigate to x=<loc0768>, y=<loc0256>"
    batch = processor(
        images=_image(), text=processor.image_token + prompt, suffix=target, return_tensors="pt"
    )
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=lr)
    model.train()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        for _ in range(steps):
            loss = model(**batch).loss
            opt.zero_grad()
            loss.backward()
            opt.step()
    model.eval()
    return float(loss.detach())


@pytest.fixture(scope="module", autouse=True)
def _one_thread() -> Any:
    """A toy model gains nothing from threads, and they stall when the cores are shared."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def tiny_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_paligemma(tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="module")
def tiny(tiny_dir: Path) -> PaliGemmaPlanner:
    return PaliGemmaPlanner.from_pretrained(tiny_dir)


@pytest.fixture(scope="module")
def taught_dir(tiny_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny model fine-tuned (all weights) to answer PATH_A."""
    out = tmp_path_factory.mktemp("taught")
    processor = transformers.AutoProcessor.from_pretrained(tiny_dir, local_files_only=True)
    model = transformers.PaliGemmaForConditionalGeneration.from_pretrained(
        tiny_dir, local_files_only=True
    )
    loss = _teach(model, processor, encode_path(PATH_A), steps=150, lr=1e-2)
    assert loss < 0.05, loss
    model.save_pretrained(out)
    processor.save_pretrained(out)
    return out


@pytest.fixture(scope="module")
def lora_dirs(taught_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two LoRA adapters on the taught model: 'fresh' (B = 0, peft's init) and 'b' (taught
    PATH_B, so B != 0). The paper's LoRA targets; rank 8 instead of 16 at this width."""
    dirs = {}
    for name in ("fresh", "b"):
        model = transformers.PaliGemmaForConditionalGeneration.from_pretrained(
            taught_dir, local_files_only=True
        )
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(1)
            lora = peft.get_peft_model(
                model,
                peft.LoraConfig(r=8, lora_alpha=16, lora_dropout=0.0, target_modules=LORA_TARGETS),
            )
        if name == "b":
            processor = transformers.AutoProcessor.from_pretrained(
                taught_dir, local_files_only=True
            )
            loss = _teach(lora, processor, encode_path(PATH_B), steps=120, lr=3e-3)
            assert loss < 0.05, loss
        dirs[name] = tmp_path_factory.mktemp(f"lora_{name}")
        lora.save_pretrained(dirs[name])
    return dirs


# --- the paper's sampling settings ------------------------------------------------------------


def test_sampling_kwargs_are_the_papers() -> None:
    assert sampling_kwargs(temperature="embodiment", num_samples=7, max_new_tokens=11) == {
        "do_sample": True,
        "temperature": 0.3,
        "num_beams": 1,
        "top_k": 0,
        "top_p": 1.0,
        "num_return_sequences": 7,
        "max_new_tokens": 11,
    }


def test_temperature_presets() -> None:
    assert dict(TEMPERATURE_PRESETS) == {"navigation": 0.1, "obstacle": 1.0, "embodiment": 0.3}
    assert resolve_temperature("obstacle") == 1.0
    assert resolve_temperature(0.7) == 0.7
    for bad in ("greedy", 0.0, -0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="temperature"):
            resolve_temperature(bad)
    for bad_k in (0, -2, 2.5):
        with pytest.raises(ValueError, match="num_samples"):
            sampling_kwargs(temperature=0.1, num_samples=bad_k, max_new_tokens=8)
    with pytest.raises(ValueError, match="max_new_tokens"):
        sampling_kwargs(temperature=0.1, num_samples=1, max_new_tokens=0)


def test_generate_receives_the_papers_settings(
    tiny: PaliGemmaPlanner, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: list[dict[str, Any]] = []
    real = tiny.model.generate

    def spy(**kwargs: Any) -> Any:
        seen.append(kwargs)
        return real(**kwargs)

    monkeypatch.setattr(tiny.model, "generate", spy)
    result = tiny.plan(_image(), GOAL_PX, num_samples=3, temperature="embodiment", seed=0)
    (kw,) = seen
    assert (kw["do_sample"], kw["num_beams"], kw["top_k"], kw["top_p"]) == (True, 1, 0, 1.0)
    assert (kw["temperature"], kw["num_return_sequences"]) == (0.3, 3)
    assert result.temperature == 0.3 and result.num_samples == 3
    # the prefix-LM mask needs token_type_ids; training labels must not reach generate
    assert "token_type_ids" in kw and "labels" not in kw
    assert kw["pixel_values"].shape == (1, 3, 28, 28)


def test_checkpoint_generation_config_does_not_leak(tiny_dir: Path, tmp_path: Path) -> None:
    # A checkpoint asking for top_k=1 would make every sample the greedy one if it leaked.
    leaky = tmp_path / "leaky"
    shutil.copytree(tiny_dir, leaky)
    gen = json.loads((leaky / "generation_config.json").read_text())
    gen.update(top_k=1, repetition_penalty=3.0, do_sample=False)
    (leaky / "generation_config.json").write_text(json.dumps(gen))
    planner = PaliGemmaPlanner.from_pretrained(leaky)
    assert planner.model.generation_config.top_k is None
    r = planner.plan(_image(), GOAL_PX, num_samples=6, temperature=1.0, seed=3)
    assert len(set(r.texts)) > 1


# --- the whole adapter on the random tiny model -----------------------------------------------


def test_plan_result_is_consistent(tiny: PaliGemmaPlanner) -> None:
    r = tiny.plan(_image(), GOAL_PX, num_samples=6, temperature=1.0, max_new_tokens=16, seed=0)
    assert r.prompt == "Navigate to x=<loc0768>, y=<loc0256>"
    assert r.image_size == (WIDTH, HEIGHT) and r.num_samples == 6 and len(r.parses) == 6
    eos = tiny.processor.tokenizer.eos_token
    paths, index = [], []
    for i, (text, parsed) in enumerate(zip(r.texts, r.parses, strict=True)):
        assert eos not in text
        again = parse_paths(text, k=5)
        assert parsed.dropped == again.dropped and len(parsed.paths) == len(again.paths)
        assert all(np.array_equal(p, q) for p, q in zip(parsed.paths, again.paths, strict=True))
        paths += parsed.paths
        index += [i] * len(parsed.paths)
    assert r.sample_index == tuple(index) and len(r.paths) == len(paths) > 0
    assert r.num_dropped == sum(len(p.dropped) for p in r.parses) > 0  # random output: junk
    for p, q, px in zip(r.paths, paths, r.pixel_paths, strict=True):
        assert p.ndim == 2 and p.shape[1] == 2 and 2 <= p.shape[0] <= 5
        np.testing.assert_array_equal(p, q)
        assert np.all((p > 0) & (p < 1))
        np.testing.assert_allclose(px, p * [WIDTH, HEIGHT], rtol=0, atol=1e-12)


def test_same_seed_same_samples(tiny: PaliGemmaPlanner) -> None:
    img = _image()
    state = torch.get_rng_state()
    a = tiny.plan(img, GOAL_PX, num_samples=4, temperature=1.0, seed=11)
    assert torch.equal(torch.get_rng_state(), state)  # the caller's generator is untouched
    b = tiny.plan(img, GOAL_PX, num_samples=4, temperature=1.0, seed=11)
    c = tiny.plan(img, GOAL_PX, num_samples=4, temperature=1.0, seed=12)
    assert a.texts == b.texts and a.seed == 11
    assert a.texts != c.texts
    assert len(set(a.texts)) > 1  # the K samples are K draws, not one repeated


def test_low_temperature_sampling_is_greedy(tiny: PaliGemmaPlanner) -> None:
    # Temperature reaches the sampler: at T -> 0 every sample is the greedy (argmax) decode.
    img = _image()
    r = tiny.plan(img, GOAL_PX, num_samples=3, temperature=1e-5, max_new_tokens=12, seed=5)
    proc = tiny.processor
    inputs = proc(images=img, text=proc.image_token + r.prompt, return_tensors="pt")
    inputs.pop("labels")
    with torch.inference_mode():
        out = tiny.model.generate(**inputs, do_sample=False, max_new_tokens=12)
    greedy = tiny._decode(out[0, inputs["input_ids"].shape[1] :].tolist())
    assert r.texts == (greedy,) * 3


def test_goal_units_and_preference(tiny: PaliGemmaPlanner) -> None:
    img = _image()
    px = tiny.plan(img, GOAL_PX, num_samples=1, max_new_tokens=2, seed=0)
    nx = tiny.plan(img, (0.75, 0.25), goal_units="normalised", num_samples=1, max_new_tokens=2)
    assert px.prompt == nx.prompt
    pref = tiny.plan(
        img, GOAL_PX, preference="Stay on the right of the people.", num_samples=1, seed=0
    )
    assert pref.prompt == "Navigate to x=<loc0768>, y=<loc0256>.Stay on the right of the people."


def test_bfloat16_weights_on_the_cpu(tiny_dir: Path) -> None:
    # The paper serves in bfloat16; the pixel values must follow the weights' dtype.
    planner = PaliGemmaPlanner.from_pretrained(tiny_dir, dtype="bfloat16")
    assert {p.dtype for p in planner.model.parameters()} == {torch.bfloat16}
    r = planner.plan(_image(), GOAL_PX, num_samples=2, temperature=1.0, max_new_tokens=6, seed=0)
    assert r.num_samples == 2 and all(len(t) > 0 for t in r.texts)
    for bad in ("int8", "float99", 3):
        with pytest.raises(ValueError, match="dtype"):
            PaliGemmaPlanner.from_pretrained(tiny_dir, dtype=bad)  # type: ignore[arg-type]


def test_tiny_checkpoint_is_reproducible(tiny_dir: Path, tmp_path: Path) -> None:
    from safetensors.torch import load_file

    again = write_tiny_paligemma(tmp_path / "again")
    other = write_tiny_paligemma(tmp_path / "other", TinyPaliGemmaConfig(seed=1))
    w0, w1, w2 = (load_file(d / "model.safetensors") for d in (tiny_dir, again, other))
    assert w0.keys() == w1.keys() and all(torch.equal(w0[k], w1[k]) for k in w0)
    assert not all(torch.equal(w0[k], w2[k]) for k in w0)


# --- decoding a known answer; the LoRA adapter --------------------------------------------------


def _assert_every_sample_is(r: Any, path: np.ndarray) -> None:
    assert len(r.paths) == r.num_samples and r.num_dropped == 0
    for p, px in zip(r.paths, r.pixel_paths, strict=True):
        assert p.shape == (5, 2)
        assert np.max(np.abs(p - path)) <= HALF_BIN
        assert np.max(np.abs(px - path * [WIDTH, HEIGHT])) <= HALF_BIN * WIDTH


def test_taught_model_answers_its_path(taught_dir: Path) -> None:
    planner = PaliGemmaPlanner.from_pretrained(taught_dir)
    r = planner.plan(_image(), GOAL_PX, num_samples=5, temperature="navigation", seed=0)
    assert r.texts == (encode_path(PATH_A),) * 5
    _assert_every_sample_is(r, PATH_A)


@pytest.mark.parametrize("merge", [True, False])
def test_lora_adapter_is_applied(taught_dir: Path, lora_dirs: dict[str, Path], merge: bool) -> None:
    img = _image()
    base = PaliGemmaPlanner.from_pretrained(taught_dir)
    fresh = PaliGemmaPlanner.from_pretrained(
        taught_dir, adapter_dir=lora_dirs["fresh"], merge_adapter=merge
    )
    tuned = PaliGemmaPlanner.from_pretrained(
        taught_dir, adapter_dir=lora_dirs["b"], merge_adapter=merge
    )
    assert isinstance(tuned.model, peft.PeftModel) is not merge
    kw: dict[str, Any] = {"num_samples": 4, "temperature": "navigation", "seed": 2}
    assert fresh.plan(img, GOAL_PX, **kw).texts == base.plan(img, GOAL_PX, **kw).texts
    _assert_every_sample_is(tuned.plan(img, GOAL_PX, **kw), PATH_B)
    # and the adapter changes the model itself, not only the sampled text
    inputs = base.processor(images=img, text="<image>Navigate", return_tensors="pt")
    inputs.pop("labels")
    with torch.inference_mode():
        lb, lf, lt = (p.model(**inputs).logits for p in (base, fresh, tuned))
    torch.testing.assert_close(lf, lb, rtol=1e-5, atol=1e-5)
    assert (lt - lb).abs().max() > 1.0


def _rewrite_adapter(src: Path, dst: Path, rename: list[tuple[str, str]]) -> Path:
    from safetensors.torch import load_file, save_file

    shutil.copytree(src, dst)
    weights = load_file(src / "adapter_model.safetensors")
    renamed = {}
    for key, value in weights.items():
        for old, new in rename:
            key = key.replace(old, new)
        renamed[key] = value
    save_file(renamed, dst / "adapter_model.safetensors")
    return dst


def test_adapter_in_transformers4_layout_loads(
    taught_dir: Path, lora_dirs: dict[str, Path], tmp_path: Path
) -> None:
    # Adapters trained under transformers 4 (as the paper's was) name modules the old way:
    # language_model.model.layers, vision_tower.vision_model.encoder.
    old = _rewrite_adapter(
        lora_dirs["b"],
        tmp_path / "old_layout",
        [
            ("base_model.model.model.language_model.", "base_model.model.language_model.model."),
            ("base_model.model.model.vision_tower.", "base_model.model.vision_tower.vision_model."),
        ],
    )
    new = PaliGemmaPlanner.from_pretrained(taught_dir, adapter_dir=lora_dirs["b"])
    legacy = PaliGemmaPlanner.from_pretrained(taught_dir, adapter_dir=old)
    inputs = new.processor(images=_image(), text="<image>Navigate", return_tensors="pt")
    inputs.pop("labels")
    with torch.inference_mode():
        torch.testing.assert_close(legacy.model(**inputs).logits, new.model(**inputs).logits)


def test_adapter_that_does_not_fit_is_refused(
    taught_dir: Path, lora_dirs: dict[str, Path], tmp_path: Path
) -> None:
    wrong = _rewrite_adapter(lora_dirs["b"], tmp_path / "wrong", [("layers.0.", "layers.7.")])
    with pytest.raises(ValueError, match="does not fit the checkpoint"):
        PaliGemmaPlanner.from_pretrained(taught_dir, adapter_dir=wrong)


# --- bad input --------------------------------------------------------------------------------


def test_missing_directories_are_named(tmp_path: Path, tiny_dir: Path) -> None:
    missing = tmp_path / "no_such_checkpoint"
    with pytest.raises(FileNotFoundError, match="no_such_checkpoint"):
        PaliGemmaPlanner.from_pretrained(missing)
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"lacks \['config.json'\]"):
        PaliGemmaPlanner.from_pretrained(tmp_path / "empty")
    with pytest.raises(FileNotFoundError, match="no_such_adapter"):
        PaliGemmaPlanner.from_pretrained(tiny_dir, adapter_dir=tmp_path / "no_such_adapter")


def test_missing_extra_names_the_install_command(
    tiny_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "transformers", None)  # import transformers -> ImportError
    with pytest.raises(ImportError, match=r"pip install -e '\.\[vlm\]'"):
        PaliGemmaPlanner.from_pretrained(tiny_dir)


def test_bad_plan_inputs(tiny: PaliGemmaPlanner) -> None:
    img = _image()
    with pytest.raises(ValueError, match="outside the 60 x 40 image"):
        tiny.plan(img, (61.0, 10.0))
    with pytest.raises(ValueError, match="outside"):
        tiny.plan(img, (0.5, 1.5), goal_units="normalised")
    with pytest.raises(ValueError, match="goal must be two finite numbers"):
        tiny.plan(img, (np.nan, 3.0))
    with pytest.raises(ValueError, match="uint8"):
        tiny.plan(img.astype(np.float32), GOAL_PX)
    with pytest.raises(ValueError, match="unknown temperature preset"):
        tiny.plan(img, GOAL_PX, temperature="fast")


def test_mismatched_processor_is_refused(tiny: PaliGemmaPlanner, tiny_dir: Path) -> None:
    processor = transformers.AutoProcessor.from_pretrained(tiny_dir, local_files_only=True)
    processor.image_seq_length = 9
    with pytest.raises(ValueError, match="image_seq_length 9"):
        PaliGemmaPlanner(tiny.model, processor)


def test_import_does_not_load_transformers() -> None:
    code = (
        "import sys, vamos_sim.planner as p; "
        "assert 'vamos_sim.planner.paligemma' not in sys.modules; "
        "from vamos_sim.planner.paligemma import PaliGemmaPlanner; "
        "assert p.PaliGemmaPlanner is PaliGemmaPlanner and p.TEMPERATURE_PRESETS['obstacle'] == 1; "
        "assert 'transformers' not in sys.modules and 'peft' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_vlm_data_records_feed_the_processor_for_fine_tuning(tiny_dir: Path) -> None:
    """A hindsight record (prompt, target) goes through PaliGemma's processor as prompt and
    suffix: every location token is one token, and the loss covers exactly the target + eos."""
    from vamos_sim.planner.camera import CameraMount, CameraRig, PinholeCamera
    from vamos_sim.planner.labels import HindsightConfig, hindsight_labels
    from vamos_sim.terrain import Terrain

    rig = CameraRig(
        camera=PinholeCamera.from_fov(width=224, height=224, fovy_deg=70.0),
        mount=CameraMount(position=(0.3, 0.0, 0.5), pitch=0.5),
    )
    t = np.arange(0.0, 10.0, 0.1)
    poses = np.column_stack([2 + t, 10 + 0.02 * t**2, 0.04 * t])
    flat = Terrain(heights=np.zeros((200, 200), np.float32), cell_size=0.1)
    labels, _ = hindsight_labels(t, poses, rig, flat, horizon="short", config=HindsightConfig())
    rec = labels[3].record(None)
    processor = transformers.AutoProcessor.from_pretrained(tiny_dir, local_files_only=True)
    tok = processor.tokenizer
    batch = processor(
        images=_image(),
        text=processor.image_token + rec["prompt"],
        suffix=rec["target"],
        return_tensors="pt",
    )
    ids = batch["input_ids"][0].tolist()
    loss_ids = [i for i, lab in zip(ids, batch["labels"][0].tolist(), strict=True) if lab != -100]
    target_ids = tok.convert_tokens_to_ids(parse_tokens(rec["target"]))
    assert loss_ids == [*target_ids, tok.eos_token_id]
    goal_ids = tok.convert_tokens_to_ids(parse_tokens(rec["prompt"]))
    assert len(goal_ids) == 2 and all(g in ids for g in goal_ids)
    assert tok.unk_token_id not in target_ids + goal_ids


def parse_tokens(text: str) -> list[str]:
    import re

    return re.findall(r"<loc\d{4}>", text)
