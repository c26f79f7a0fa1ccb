#!/usr/bin/env python3
"""Export a trained sim-clip checkpoint to a gamap model directory.

Same files, graph interface and manifest keys as the CLIP fixture (tests/fixtures/clip-tiny,
scripts/clip/export_clip.py):

* ``image.onnx``: ``pixel_values`` f32 [N,3,S,S] -> ``image_embeds`` f32 [N,D] (unnormalised).
* ``text.onnx``: ``input_ids`` i64 [N,77] (CLIP BPE ids) -> ``text_embeds`` f32 [N,D]. The
  49408-entry int64 table mapping CLIP ids to the model's few hundred tokens is inside the graph.
* ``gradient.onnx``: ``pixel_values`` f32 [N,3,S,S], ``text_embeds`` f32 [C,D] (L2-normalised)
  -> ``cosine`` f32 [N,C], ``relevance`` f32 [N,C,G,G]: Grad-CAM at the last conv block.
  A = that block's output [N,K,G,G]; embed = W * mean_ij(A) + b; cos = <embed/|embed|, text>;
  alpha[n,c,k] = mean over the G*G cells of d cos[n,c] / d A[n,k,i,j];
  relevance = relu(sum_k alpha * A), raw. The gradient is written out in closed form (the head
  after A is linear, so d cos / d A is exact and cheap) and checked against torch.autograd.
* ``tokenizer.json`` + ``TOKENIZER-LICENSE.md``: copied from tests/fixtures/clip-tiny.
* ``model.toml``; ``eval.json`` (the held-out metrics of the run).

Every graph is checked against PyTorch with onnxruntime (N in {1, 3}, C in {1, 4}); the script
fails above ``--tol`` (1e-5).

    /work/pytools/bin/python scripts/train/export_sim_clip.py \
        --run /work/simdata/runs/sim-clip-v1 --out models/sim-clip
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
import train_sim_clip as tsc  # noqa: E402

FIXTURE = tsc.REPO / "tests/fixtures/clip-tiny"


class ImageEncoder(nn.Module):
    def __init__(self, model):
        super().__init__()
        self.image = model.image

    def forward(self, pixel_values):
        return self.image(pixel_values)


class TextEncoder(nn.Module):
    def __init__(self, model):
        super().__init__()
        self.text = model.text

    def forward(self, input_ids):
        return self.text(input_ids)


class GradCam(nn.Module):
    """Cosine and closed-form Grad-CAM at the last conv block for every (image, text) pair."""

    def __init__(self, model):
        super().__init__()
        self.image = model.image

    def forward(self, pixel_values, text_embeds):
        a = self.image.feature_map(pixel_values)                  # [N, K, G, G]
        g = a.shape[2] * a.shape[3]
        e = self.image.head(a)                                    # [N, D]
        norm = e.norm(dim=-1, keepdim=True)
        eh = e / norm
        cos = eh @ text_embeds.T                                  # [N, C]
        # d cos[n,c] / d e[n] = (t_c - cos[n,c] * eh[n]) / |e[n]|
        ge = (text_embeds.unsqueeze(0) - cos.unsqueeze(-1) * eh.unsqueeze(1)) / norm.unsqueeze(1)
        gp = ge @ self.image.proj.weight                          # d cos / d pooled: [N, C, K]
        alpha = gp / g                                            # mean_ij of d cos / d A_kij
        rel = torch.relu(torch.einsum("nck,nkij->ncij", alpha, a))
        return cos, rel


def gradcam_autograd(model, pv, te):
    """Reference Grad-CAM with torch.autograd (A the leaf), for the closed-form check."""
    with torch.enable_grad():
        a = model.image.feature_map(pv).detach()
        n, k, gh, gw = a.shape
        c = te.shape[0]
        leaf = a.unsqueeze(1).expand(n, c, k, gh, gw).reshape(n * c, k, gh, gw).requires_grad_(True)
        e = F.normalize(model.image.head(leaf), dim=-1)
        cos = (e * te.repeat(n, 1)).sum(-1)
        (grad,) = torch.autograd.grad(cos.sum(), leaf)
        alpha = grad.mean(dim=(2, 3)).reshape(n, c, k)
        rel = torch.relu(torch.einsum("nck,nkij->ncij", alpha, a))
        return cos.reshape(n, c).detach(), rel.detach()


def _export(module, args, path: Path, input_names, output_names, dynamic_shapes):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prog = torch.onnx.export(module, args, None, dynamo=True, input_names=input_names,
                                 output_names=output_names, dynamic_shapes=dynamic_shapes,
                                 external_data=False, verbose=False)
    prog.save(str(path), external_data=False)


def _session(path: Path):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 2
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def check(model, out: Path, size: int, dim: int, tok) -> dict:
    gen = torch.Generator().manual_seed(1234)
    img, txt, grd = (_session(out / f) for f in ("image.onnx", "text.onnx", "gradient.onnx"))
    diffs = {}
    gc = GradCam(model)
    texts = ["backrest", "a photo of a sofa backrest", "screen", "leaves", "", "sitting",
             "tv screen", "the floor", "couch"]
    with torch.no_grad():
        for n in (1, 3):
            pv = torch.rand(n, 3, size, size, generator=gen) * 4 - 2
            ref = ImageEncoder(model)(pv).numpy()
            got = img.run(["image_embeds"], {"pixel_values": pv.numpy()})[0]
            diffs[f"image N={n}"] = float(np.abs(got - ref).max())
            ids = torch.from_numpy(tsc.tokenize(tok, texts[:n] if n == 1 else texts))
            if n == 3:
                # Random CLIP ids too (mostly ignored tokens) next to real captions.
                rnd = torch.randint(0, 49406, (3, 77), generator=gen)
                rnd[:, 0] = tsc.SOT_ID
                ids = torch.cat([ids, rnd])
            ref = TextEncoder(model)(ids).numpy()
            got = txt.run(["text_embeds"], {"input_ids": ids.numpy()})[0]
            diffs[f"text N={len(ids)}"] = float(np.abs(got - ref).max())
            for c in (1, 4):
                te = F.normalize(torch.randn(c, dim, generator=gen), dim=-1)
                rc, rr = gc(pv, te)
                ac, ar = gradcam_autograd(model, pv, te)
                scale = max(float(ar.abs().max()), 1e-30)
                diffs[f"closed-form vs autograd relevance/max N={n} C={c}"] = float(
                    (rr - ar).abs().max() / scale)
                diffs[f"closed-form vs autograd cosine N={n} C={c}"] = float((rc - ac).abs().max())
                oc, orr = grd.run(["cosine", "relevance"],
                                  {"pixel_values": pv.numpy(), "text_embeds": te.numpy()})
                assert oc.shape == (n, c) and orr.shape == rr.shape, (oc.shape, orr.shape)
                diffs[f"gradient cosine N={n} C={c}"] = float(np.abs(oc - rc.numpy()).max())
                diffs[f"gradient relevance/max N={n} C={c}"] = float(
                    np.abs(orr - rr.numpy()).max() / max(float(rr.abs().max()), 1e-30))
    return diffs


def write_manifest(out: Path, *, dim, size, grid, mean, std, logit_scale, made_by, description):
    def f(xs):
        return "[" + ", ".join(repr(float(x)) for x in xs) + "]"

    lines = [
        f"name = {json.dumps(out.resolve().name)}",  # the directory's name, as configs name it
        f"description = {json.dumps(description)}",
        f"embedding_dim = {dim}",
        "# Multiplier CLIP applies to cosines before a softmax (exp of the learned log scale).",
        f"logit_scale = {logit_scale!r}",
        "",
        "[image]",
        'file = "image.onnx"',
        'input = "pixel_values"',
        'output = "image_embeds"',
        f"size = {size}",
        f"mean = {f(mean)}",
        f"std = {f(std)}",
        "",
        "[text]",
        'file = "text.onnx"',
        'input = "input_ids"',
        'output = "text_embeds"',
        'tokenizer = "tokenizer.json"',
        f"context_length = {tsc.CONTEXT_LENGTH}",
        "",
        "[gradient]",
        'file = "gradient.onnx"',
        'image_input = "pixel_values"',
        'text_input = "text_embeds"',
        'cosine_output = "cosine"',
        'relevance_output = "relevance"',
        f"grid = {grid}",
        "",
        "[provenance]",
        f"made_by = {json.dumps(made_by)}",
        'licence = "MIT OR Apache-2.0 (trained by this project on its own simulator)"',
        "",
    ]
    (out / "model.toml").write_text("\n".join(lines), encoding="utf-8")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True, help="training run folder (ckpt.pt)")
    ap.add_argument("--out", type=Path, required=True, help="model directory to write")
    ap.add_argument("--made-by", default=None,
                    help="provenance: the commands that made the data and the run")
    ap.add_argument("--tol", type=float, default=1e-5)
    args = ap.parse_args(argv)

    torch.set_num_threads(2)
    torch.set_grad_enabled(False)
    ckpt = torch.load(args.run / "ckpt.pt", weights_only=False)
    model = tsc.SimClip(np.asarray(ckpt["table"]), len(ckpt["vocab"]), ckpt["dim"], ckpt["width"],
                        ckpt.get("blocks", 1))
    model.load_state_dict(ckpt["state_dict"])
    model.eval()
    size, dim, grid = ckpt["size"], ckpt["dim"], ckpt["grid"]
    tok = tsc.load_tokenizer()

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    from torch.export import Dim

    # Example sizes (N = 2, C = 5) differ from every fixed size (3, S, D, K, G).
    pv = torch.randn(2, 3, size, size)
    assert not {2, 5} & {3, size, dim, grid, 4 * ckpt["width"]}
    _export(ImageEncoder(model), (pv,), out / "image.onnx", ["pixel_values"], ["image_embeds"],
            {"pixel_values": {0: Dim("N")}})
    ids = torch.from_numpy(tsc.tokenize(tok, ["backrest", "a photo of a chair"]))
    _export(TextEncoder(model), (ids,), out / "text.onnx", ["input_ids"], ["text_embeds"],
            {"input_ids": {0: Dim("N")}})
    te = F.normalize(torch.randn(5, dim), dim=-1)
    _export(GradCam(model), (pv, te), out / "gradient.onnx", ["pixel_values", "text_embeds"],
            ["cosine", "relevance"], ({0: Dim("N")}, {0: Dim("C")}))
    for name in ("tokenizer.json", "TOKENIZER-LICENSE.md"):
        shutil.copyfile(FIXTURE / name, out / name)
    metrics = json.loads((args.run / "metrics.json").read_text())
    metrics.pop("concept_stats", None)
    (out / "eval.json").write_text(json.dumps(metrics, indent=1) + "\n")
    made_by = args.made_by or f"scripts/train/export_sim_clip.py --run {args.run} --out {out}"
    n_blocks = 4 + ckpt.get("blocks", 1)
    description = (f"Small image-text dual encoder ({n_blocks}-block CNN on {size}x{size} patches, bag-of-BPE-token "
                   "text tower) trained by gamap on its own simulator's renders; sofa held out "
                   "(its name is unknown to the model). Not a general-purpose CLIP.")
    write_manifest(out, dim=dim, size=size, grid=grid, mean=ckpt["mean"], std=ckpt["std"],
                   logit_scale=float(model.log_scale.exp()), made_by=made_by,
                   description=description)
    total = 0
    for f in sorted(out.iterdir()):
        total += f.stat().st_size
        print(f"{f}: {f.stat().st_size} bytes")
    print(f"total {total / 1e6:.2f} MB")
    diffs = check(model, out, size, dim, tok)
    worst = 0.0
    for k, v in diffs.items():
        print(f"max |diff| {k}: {v:.3g}")
        worst = max(worst, v)
    if worst > args.tol:
        print(f"FAIL: {worst:.3g} > tol {args.tol}", file=sys.stderr)
        return 1
    print(f"OK: all within {args.tol}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
