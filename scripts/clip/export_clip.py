#!/usr/bin/env python3
"""Export a ``transformers`` CLIPModel to a gamap model directory (ONNX graphs + ``model.toml``).

Modes:

* ``--tiny --seed 0``: a random-weight CLIP-architecture model (ViT-B/32 layout, width 64,
  2 layers) for parity tests. Reproducible: weights come from ``torch.manual_seed(seed)``.
* ``--from DIR``: a local transformers checkpoint directory (``config.json`` +
  ``model.safetensors``), e.g. a downloaded ``openai/clip-vit-base-patch32``. Never touches the
  network (``local_files_only=True``).
* ``--int8``: also write ``image_int8.onnx`` and ``text_int8.onnx`` with
  ``onnxruntime.quantization.quantize_dynamic`` (weights int8, activations dynamic uint8).

Written files (fixed names, described in ``model.toml``):

* ``image.onnx``: ``pixel_values`` f32 [N,3,S,S] -> ``image_embeds`` f32 [N,D] (projected,
  not L2-normalised).
* ``text.onnx``: ``input_ids`` i64 [N,77] -> ``text_embeds`` f32 [N,D] (projected, not
  normalised). Pooling takes the first position of id 49407 (``<|endoftext|>``).
* ``gradient.onnx``: ``pixel_values`` f32 [N,3,S,S], ``text_embeds`` f32 [C,D] (L2-normalised)
  -> ``cosine`` f32 [N,C], ``relevance`` f32 [N,C,G,G]: Grad-CAM at the input of the last
  vision block (see ``GradCam`` below).
* ``tokenizer.json``: built by ``make_tokenizer.py`` from open_clip's BPE vocabulary.
* ``model.toml``: the manifest.

Every graph is checked against PyTorch with onnxruntime; the max abs differences are printed and
the script fails if any exceeds ``--tol`` (default 1e-5).

Usage::

    python scripts/clip/export_clip.py --tiny --seed 0 --out tests/fixtures/clip-tiny
    python scripts/clip/export_clip.py --from /path/to/clip-vit-base-patch32 --out models/clip-b32 --int8
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
import make_tokenizer  # noqa: E402

CONTEXT_LENGTH = 77
CLIP_MEAN = [0.48145466, 0.4578275, 0.40821073]
CLIP_STD = [0.26862954, 0.26130258, 0.27577711]


# ----------------------------------------------------------------------------- model building
def tiny_config():
    """The small CLIPConfig of the test fixture."""
    from transformers import CLIPConfig

    cfg = CLIPConfig(
        text_config=dict(
            hidden_size=64, num_hidden_layers=2, num_attention_heads=2, intermediate_size=128,
            vocab_size=49408, max_position_embeddings=CONTEXT_LENGTH,
            # transformers 5.x pools the text tower at the first position where
            # input_ids == eos_token_id (unless eos_token_id == 2, the legacy argmax path).
            eos_token_id=make_tokenizer.EOT_ID, bos_token_id=make_tokenizer.SOT_ID, pad_token_id=0,
        ),
        vision_config=dict(
            image_size=224, patch_size=32, hidden_size=64, num_hidden_layers=2,
            num_attention_heads=2, intermediate_size=128,
        ),
        projection_dim=64,
    )
    return cfg


def build_tiny(seed: int):
    from transformers import CLIPModel

    cfg = tiny_config()
    cfg._attn_implementation = "eager"
    torch.manual_seed(seed)
    model = CLIPModel(cfg)
    return model.eval()


def load_model(src: str | None, tiny: bool, seed: int):
    """A CLIPModel in eval mode with eager attention (plain matmul + softmax, exports cleanly)."""
    if tiny:
        return build_tiny(seed)
    from transformers import CLIPModel

    model = CLIPModel.from_pretrained(src, local_files_only=True, attn_implementation="eager")
    return model.eval()


# ----------------------------------------------------------------------------- wrappers
class ImageEncoder(torch.nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, pixel_values):
        return self.model.get_image_features(pixel_values=pixel_values).pooler_output


class TextEncoder(torch.nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, input_ids):
        return self.model.get_text_features(input_ids=input_ids).pooler_output


class GradCam:
    """Cosine and Grad-CAM relevance for every (image, text) pair, as one traceable function.

    A = hidden states at the input of the last vision block, [N, 1+G*G, W], computed once per
    image. A is repeated to the N*C pairs and made the leaf; the last block, post-layernorm and
    projection run on the pairs; cos[n,c] = <normalize(embed[n,c]), text_embeds[c]>. One backward
    of sum(cos) gives g = d cos[n,c] / d A_(n,c) for all pairs at once (pairs are independent).
    alpha[n,c,k] = mean over the G*G patch tokens of g[.., k];
    relevance[n,c,i] = relu(sum_k alpha[n,c,k] * A[n,1+i,k]), reshaped row-major to [G, G].
    """

    def __init__(self, model):
        self.vm = model.vision_model
        self.proj = model.visual_projection
        vc = model.config.vision_config
        self.grid = vc.image_size // vc.patch_size

    def __call__(self, pixel_values, text_embeds):
        vm = self.vm
        with torch.enable_grad():
            h = vm.pre_layrnorm(vm.embeddings(pixel_values))
            for layer in vm.encoder.layers[:-1]:
                h = layer(h, None)
            a = h.detach()
            n, t, w = a.shape
            c, d = text_embeds.shape
            leaf = a.unsqueeze(1).expand(n, c, t, w).reshape(n * c, t, w)
            leaf = leaf.detach().requires_grad_(True)
            out = vm.encoder.layers[-1](leaf, None)
            emb = self.proj(vm.post_layernorm(out[:, 0, :]))
            emb = emb / emb.norm(dim=-1, keepdim=True)
            txt = text_embeds.unsqueeze(0).expand(n, c, d).reshape(n * c, d)
            cos = (emb * txt).sum(-1)
            (g,) = torch.autograd.grad(cos.sum(), leaf)
            alpha = g[:, 1:, :].reshape(n, c, t - 1, w).mean(2)  # [N, C, W]
            rel = torch.relu(torch.einsum("nck,nik->nci", alpha, a[:, 1:, :]))  # [N, C, G*G]
            return (cos.reshape(n, c).detach(),
                    rel.reshape(n, c, self.grid, self.grid).detach())


# ----------------------------------------------------------------------------- export
def _export(module, args, path: Path, input_names, output_names, dynamic_shapes):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prog = torch.onnx.export(
            module, args, None, dynamo=True, input_names=input_names,
            output_names=output_names, dynamic_shapes=dynamic_shapes, external_data=False,
            verbose=False,
        )
    prog.save(str(path), external_data=False)


def export_image(model, path: Path, size: int):
    from torch.export import Dim

    x = torch.randn(2, 3, size, size)
    _export(ImageEncoder(model), (x,), path, ["pixel_values"], ["image_embeds"],
            {"pixel_values": {0: Dim("N")}})


def export_text(model, path: Path):
    from torch.export import Dim

    ids = torch.zeros(2, CONTEXT_LENGTH, dtype=torch.int64)
    ids[:, 0] = make_tokenizer.SOT_ID
    ids[:, 5] = make_tokenizer.EOT_ID
    _export(TextEncoder(model), (ids,), path, ["input_ids"], ["text_embeds"],
            {"input_ids": {0: Dim("N")}})


def export_gradient(model, path: Path, size: int, dim: int):
    """make_fx (symbolic) traces forward + backward into a plain aten graph, which the dynamo
    exporter then turns into ONNX (autograd.grad inside a module given straight to the exporter
    fails)."""
    from torch.export import Dim
    from torch.fx.experimental.proxy_tensor import make_fx

    fn = GradCam(model)
    # Example sizes must differ from every other input dim (3, 64, 224): symbolic tracing gives
    # equal sizes the same symbol ("duck sizing"), which would pin N or C to a constant.
    pv = torch.randn(2, 3, size, size)
    te = F.normalize(torch.randn(5, dim), dim=-1)
    assert len({2, 5} & {3, size, dim}) == 0
    gm = make_fx(fn, tracing_mode="symbolic", _allow_non_fake_inputs=True)(pv, te)
    _export(gm, (pv, te), path, ["pixel_values", "text_embeds"], ["cosine", "relevance"],
            ({0: Dim("N")}, {0: Dim("C")}))


def quantize(src: Path, dst: Path):
    from onnxruntime.quantization import QuantType, quantize_dynamic

    quantize_dynamic(str(src), str(dst), weight_type=QuantType.QInt8)


# ----------------------------------------------------------------------------- checks
def _session(path: Path):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 2
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def _random_ids(gen: torch.Generator, n: int) -> torch.Tensor:
    """n token rows shaped like tokenizer output: sot, random body of random length, eot, 0s."""
    ids = torch.zeros(n, CONTEXT_LENGTH, dtype=torch.int64)
    for i in range(n):
        length = int(torch.randint(0, CONTEXT_LENGTH - 1, (1,), generator=gen))
        body = torch.randint(0, 49406, (length,), generator=gen).tolist()
        ids[i] = torch.tensor(make_tokenizer.assemble(body))
    return ids


def check(model, out: Path, size: int, dim: int, tol: float) -> dict:
    """onnxruntime vs PyTorch on random inputs; N in {1, 3} (and C in {1, 4} for the gradient
    graph). Returns the max abs differences."""
    gen = torch.Generator().manual_seed(1234)
    diffs = {}
    img = _session(out / "image.onnx")
    txt = _session(out / "text.onnx")
    grd = _session(out / "gradient.onnx")
    fn = GradCam(model)
    with torch.no_grad():
        for n in (1, 3):
            # Pixel statistics like normalised images (roughly in [-1.8, 2.2]).
            pv = torch.rand(n, 3, size, size, generator=gen) * 4 - 1.8
            ref = ImageEncoder(model)(pv).numpy()
            got = img.run(["image_embeds"], {"pixel_values": pv.numpy()})[0]
            diffs[f"image N={n}"] = float(np.abs(got - ref).max())
            ids = _random_ids(gen, n)
            ref = TextEncoder(model)(ids).numpy()
            got = txt.run(["text_embeds"], {"input_ids": ids.numpy()})[0]
            diffs[f"text N={n}"] = float(np.abs(got - ref).max())
            for c in (1, 4):
                te = F.normalize(torch.randn(c, dim, generator=gen), dim=-1)
                rc, rr = fn(pv, te)
                gc, gr = grd.run(["cosine", "relevance"],
                                 {"pixel_values": pv.numpy(), "text_embeds": te.numpy()})
                assert gc.shape == (n, c) and gr.shape == (n, c, fn.grid, fn.grid)
                diffs[f"gradient cosine N={n} C={c}"] = float(np.abs(gc - rc.numpy()).max())
                scale = max(float(rr.abs().max()), 1e-30)
                diffs[f"gradient relevance/max N={n} C={c}"] = float(
                    np.abs(gr - rr.numpy()).max() / scale)
    return diffs


# ----------------------------------------------------------------------------- manifest
def _toml_str(s: str) -> str:
    return json.dumps(s, ensure_ascii=False)


def _toml_floats(xs) -> str:
    return "[" + ", ".join(repr(float(x)) for x in xs) + "]"


def write_manifest(out: Path, *, name: str, description: str, dim: int, size: int, grid: int,
                   mean, std, logit_scale: float, made_by: str, licence: str, int8: bool):
    lines = [
        f"name = {_toml_str(name)}",
        f"description = {_toml_str(description)}",
        f"embedding_dim = {dim}",
        "# Multiplier CLIP applies to cosines before a softmax (exp of the learned log scale).",
        f"logit_scale = {logit_scale!r}",
        "",
        "[image]",
        'file = "image.onnx"',
        'input = "pixel_values"',
        'output = "image_embeds"',
        f"size = {size}",
        f"mean = {_toml_floats(mean)}",
        f"std = {_toml_floats(std)}",
        "",
        "[text]",
        'file = "text.onnx"',
        'input = "input_ids"',
        'output = "text_embeds"',
        'tokenizer = "tokenizer.json"',
        f"context_length = {CONTEXT_LENGTH}",
        "",
        "[gradient]",
        'file = "gradient.onnx"',
        'image_input = "pixel_values"',
        'text_input = "text_embeds"',
        'cosine_output = "cosine"',
        'relevance_output = "relevance"',
        f"grid = {grid}",
        "",
    ]
    if int8:
        lines += [
            "# Optional dynamically quantised encoders (same inputs and outputs as above).",
            "[int8]",
            'image_file = "image_int8.onnx"',
            'text_file = "text_int8.onnx"',
            "",
        ]
    lines += [
        "[provenance]",
        f"made_by = {_toml_str(made_by)}",
        f"licence = {_toml_str(licence)}",
        "",
    ]
    (out / "model.toml").write_text("\n".join(lines), encoding="utf-8")


def _preprocessor_stats(src: str | None):
    """mean/std from a checkpoint's preprocessor_config.json, else OpenAI CLIP's."""
    if src:
        p = Path(src) / "preprocessor_config.json"
        if p.exists():
            cfg = json.loads(p.read_text())
            return cfg.get("image_mean", CLIP_MEAN), cfg.get("image_std", CLIP_STD)
    return CLIP_MEAN, CLIP_STD


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--tiny", action="store_true", help="random-weight tiny model")
    src.add_argument("--from", dest="src", metavar="DIR", help="local transformers checkpoint")
    ap.add_argument("--seed", type=int, default=0, help="torch.manual_seed for --tiny")
    ap.add_argument("--out", type=Path, required=True, help="model directory to write")
    ap.add_argument("--int8", action="store_true", help="also write int8 image/text encoders")
    ap.add_argument("--name", help="manifest name (default: clip-tiny-random or DIR's name)")
    ap.add_argument("--tol", type=float, default=1e-5, help="max abs diff ORT vs PyTorch")
    ap.add_argument("--no-check", action="store_true", help="skip the onnxruntime check")
    args = ap.parse_args(argv)

    if args.src and not Path(args.src, "config.json").exists():
        ap.error(f"--from {args.src}: no config.json there")

    torch.set_grad_enabled(False)
    model = load_model(args.src, args.tiny, args.seed)
    vc, tc = model.config.vision_config, model.config.text_config
    size, dim = vc.image_size, model.config.projection_dim
    grid = size // vc.patch_size
    if tc.vocab_size != 49408 or tc.max_position_embeddings != CONTEXT_LENGTH:
        print(f"warning: text vocab {tc.vocab_size} / context {tc.max_position_embeddings} "
              "differ from OpenAI CLIP's; tokenizer.json will not match", file=sys.stderr)
    eos = tc.eos_token_id
    if eos not in (2, make_tokenizer.EOT_ID):
        print(f"warning: text eos_token_id={eos}; pooling will not pick id 49407", file=sys.stderr)

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    export_image(model, out / "image.onnx", size)
    export_text(model, out / "text.onnx")
    export_gradient(model, out / "gradient.onnx", size, dim)
    make_tokenizer.build_tokenizer().save(str(out / "tokenizer.json"), pretty=False)
    if args.int8:
        quantize(out / "image.onnx", out / "image_int8.onnx")
        quantize(out / "text.onnx", out / "text_int8.onnx")

    mean, std = _preprocessor_stats(args.src)
    made_by = "scripts/clip/export_clip.py " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:])
        if not a.startswith("--out") and a != str(out))
    if args.tiny:
        name = args.name or "clip-tiny-random"
        description = ("Random-weight CLIP-architecture model (ViT 2 layers, width 64) for "
                       "parity tests; scores are meaningless.")
        licence = "MIT OR Apache-2.0 (random weights made by this project)"
    else:
        name = args.name or Path(args.src).resolve().name
        description = f"CLIP exported from the transformers checkpoint '{name}'."
        licence = "that of the source checkpoint (openai/clip-vit-base-patch32: MIT)"
    write_manifest(out, name=name, description=description, dim=dim, size=size, grid=grid,
                   mean=mean, std=std, logit_scale=float(model.logit_scale.exp()),
                   made_by=made_by, licence=licence, int8=args.int8)

    for f in sorted(out.iterdir()):
        print(f"{f}: {f.stat().st_size} bytes")
    if args.no_check:
        return 0
    diffs = check(model, out, size, dim, args.tol)
    worst = 0.0
    for k, v in diffs.items():
        print(f"max |ORT - PyTorch| {k}: {v:.3g}")
        worst = max(worst, v)
    if worst > args.tol:
        print(f"FAIL: {worst:.3g} > tol {args.tol}", file=sys.stderr)
        return 1
    print(f"OK: all within {args.tol}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
