#!/usr/bin/env python3
"""Write the PyTorch reference data the Rust CLIP tests compare against.

Outputs, under ``--out`` (default ``tests/fixtures/clip-parity``):

* ``images/*.png``: fixed test images (a crop of ``docs/render_living_room.png`` and
  deterministic synthetic ones);
* ``preprocessed/*.png``: the 224x224 uint8 RGB result of CLIP's resize + centre crop (before
  ToTensor) for every image and for a few pyramid patches, for bit-exact assertions;
* ``reference.json``: image / patch / text embeddings, cosines and Grad-CAM references computed
  with PyTorch (transformers) on the model in ``--model-dir``.

Preprocessing is OpenAI CLIP's, done with torchvision (not reimplemented): ``Resize(224,
BICUBIC)`` on the PIL image, ``CenterCrop(224)``, ``ToTensor``, ``Normalize(mean, std)``.
Every image is opened with ``PIL.Image.open(path).convert("RGB")`` first.

The script then runs onnxruntime on the exported graphs and checks they reproduce the
references (embeddings and cosines within 1e-5 abs, relevance within 1e-5 of its max); it exits
with 1 otherwise.

Usage::

    python scripts/clip/make_parity_fixtures.py --model-dir tests/fixtures/clip-tiny \
        --out tests/fixtures/clip-parity
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
from torchvision import transforms
from torchvision.transforms import InterpolationMode

sys.path.insert(0, str(Path(__file__).resolve().parent))
import export_clip  # noqa: E402
import make_tokenizer  # noqa: E402

PHRASES = ["sitting", "chair backrest", "chair seat", "chair leg", "a photo of a chair.",
           "tv screen"]
LEVELS = 3
PYRAMID_IMAGES = ["render_640x480", "synthetic_500x375"]
GRADCAM_IMAGES = ["render_640x480", "synthetic_500x375"]
# (level, index within the level) of the pyramid patches saved as PNG.
SAVED_PATCHES = [(2, 0), (2, 3), (3, 0), (3, 5), (3, 15)]


# ----------------------------------------------------------------------------- images
def make_images(repo: Path) -> dict[str, Image.Image]:
    """The test images, as PIL images in the mode they are stored in."""
    imgs = {}
    strip = Image.open(repo / "docs" / "render_living_room.png").convert("RGB")
    assert strip.size == (1920, 480), strip.size  # RGB | depth | parts panels, 640x480 each
    imgs["render_640x480"] = strip.crop((0, 0, 640, 480))

    rng = np.random.default_rng(0)
    w, h = 500, 375
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    r = 255 * x / (w - 1)
    g = 255 * y / (h - 1)
    b = 127.5 + 127.5 * np.sin(x / 17.0) * np.cos(y / 23.0)
    a = np.stack([r, g, b], -1)
    a[((x - 150) ** 2 + (y - 120) ** 2) < 60 ** 2] = (230, 40, 40)       # disc
    a[(x > 300) & (x < 460) & (y > 200) & (y < 330)] = (20, 20, 200)     # rectangle
    a[(np.abs(x - y - 60) < 3)] = (255, 255, 255)                        # diagonal line
    a[((x // 8 + y // 8) % 2 == 0) & (y > 300)] *= 0.5                    # checker strip
    noise_region = (x < 250) & (y > 250)
    a[noise_region] += rng.normal(0, 20, size=(int(noise_region.sum()), 3))
    imgs["synthetic_500x375"] = Image.fromarray(np.clip(np.rint(a), 0, 255).astype(np.uint8))

    w, h = 131, 197
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    a = np.stack([255 * (x / w), 128 + 100 * np.sin(y / 9.0), 255 * ((x + y) % 32 < 16)], -1)
    a += rng.normal(0, 6, size=a.shape)
    imgs["tall_131x197"] = Image.fromarray(np.clip(np.rint(a), 0, 255).astype(np.uint8))

    w = h = 224
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    a = np.stack([255 * ((x // 28 + y // 28) % 2), 255 * x / 223, 255 * y / 223], -1)
    imgs["square_224"] = Image.fromarray(np.clip(np.rint(a), 0, 255).astype(np.uint8))

    # Greyscale (mode "L"): convert("RGB") copies the level to R, G and B.
    w, h = 160, 120
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    a = 127.5 + 100 * np.sin(np.hypot(x - 80, y - 60) / 6.0) + rng.normal(0, 4, size=x.shape)
    imgs["grey_160x120"] = Image.fromarray(np.clip(np.rint(a), 0, 255).astype(np.uint8), "L")

    # RGBA with varying alpha: convert("RGB") drops alpha (no premultiplication, no background).
    w, h = 320, 240
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    a = np.stack([255 * x / (w - 1), 255 * (1 - y / (h - 1)), 128 + 0 * x,
                  255 * ((x // 40) % 4) / 3], -1)
    imgs["rgba_320x240"] = Image.fromarray(np.clip(np.rint(a), 0, 255).astype(np.uint8), "RGBA")
    return imgs


def resize_crop_transform(size: int):
    return transforms.Compose([
        transforms.Resize(size, interpolation=InterpolationMode.BICUBIC),
        transforms.CenterCrop(size),
    ])


def tensor_transform(mean, std):
    return transforms.Compose([transforms.ToTensor(), transforms.Normalize(mean, std)])


def resize_geometry(w: int, h: int, size: int):
    """torchvision's output size for Resize(int) (short side = size, long side truncated with
    int()) and CenterCrop's offsets (int(round(...)), round half to even)."""
    if w <= h:
        rw, rh = size, int(size * h / w)
    else:
        rw, rh = int(size * w / h), size
    left = int(round((rw - size) / 2.0))
    top = int(round((rh - size) / 2.0))
    return (rw, rh), (left, top)


def pyramid_boxes(w: int, h: int, levels: int):
    """Patches of levels k = 1..levels, n = 2^(k-1) per side, row-major within a level;
    patch (r, c) covers x in [floor(c*W/n), floor((c+1)*W/n)), same for y."""
    out = []
    for k in range(1, levels + 1):
        n = 2 ** (k - 1)
        for r in range(n):
            for c in range(n):
                out.append(dict(level=k, index=r * n + c, row=r, col=c,
                                box=[c * w // n, r * h // n, (c + 1) * w // n, (r + 1) * h // n]))
    return out


def sha256_rgb(img: Image.Image) -> str:
    assert img.mode == "RGB"
    return hashlib.sha256(img.tobytes()).hexdigest()


# ----------------------------------------------------------------------------- references
def f32list(a) -> list:
    """Nested lists of Python floats, each exactly the float32 value (repr round-trips)."""
    a = np.asarray(a, dtype=np.float32)
    return a.astype(np.float64).tolist()


def gradcam_autograd(model, pixel_values: torch.Tensor, text_unit: torch.Tensor, grid: int):
    """Grad-CAM with plain autograd through the transformers model, one (image, text) pair at a
    time: a forward pre-hook makes the last vision block's input a leaf."""
    last = model.vision_model.encoder.layers[-1]
    n_img, n_txt = pixel_values.shape[0], text_unit.shape[0]
    cos = torch.zeros(n_img, n_txt)
    rel = torch.zeros(n_img, n_txt, grid, grid)
    for n in range(n_img):
        for c in range(n_txt):
            store = {}

            def pre_hook(module, args):
                leaf = args[0].detach().requires_grad_(True)
                store["A"] = leaf
                return (leaf,) + tuple(args[1:])

            handle = last.register_forward_pre_hook(pre_hook)
            try:
                with torch.enable_grad():
                    emb = model.get_image_features(pixel_values=pixel_values[n:n + 1]).pooler_output
                    s = F.cosine_similarity(emb, text_unit[c:c + 1], dim=-1, eps=0.0)[0]
                    (g,) = torch.autograd.grad(s, store["A"])
            finally:
                handle.remove()
            a = store["A"].detach()[0]                # [1+G*G, W]
            alpha = g[0, 1:, :].mean(0)               # [W]
            cos[n, c] = s.detach()
            rel[n, c] = torch.relu(a[1:, :] @ alpha).reshape(grid, grid)
    return cos, rel


def load_model_for(model_dir: Path, manifest: dict):
    """The PyTorch model a model dir was exported from (only --tiny dirs can be rebuilt)."""
    made_by = manifest["provenance"]["made_by"]
    if "--tiny" not in made_by:
        raise SystemExit(f"{model_dir}: references need the PyTorch model; only dirs made with "
                         f"--tiny can be rebuilt (made_by = {made_by!r})")
    seed = 0
    parts = made_by.split()
    if "--seed" in parts:
        seed = int(parts[parts.index("--seed") + 1])
    return export_clip.build_tiny(seed), seed


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model-dir", type=Path, default=Path("tests/fixtures/clip-tiny"))
    ap.add_argument("--out", type=Path, default=Path("tests/fixtures/clip-parity"))
    ap.add_argument("--repo", type=Path, default=Path(__file__).resolve().parents[2],
                    help="repository root (for docs/render_living_room.png)")
    ap.add_argument("--tol", type=float, default=1e-5)
    args = ap.parse_args(argv)

    torch.set_grad_enabled(False)
    manifest = tomllib.loads((args.model_dir / "model.toml").read_text())
    mean, std, size = manifest["image"]["mean"], manifest["image"]["std"], manifest["image"]["size"]
    grid = manifest["gradient"]["grid"]
    model, seed = load_model_for(args.model_dir, manifest)

    img_dir, pre_dir = args.out / "images", args.out / "preprocessed"
    img_dir.mkdir(parents=True, exist_ok=True)
    pre_dir.mkdir(parents=True, exist_ok=True)
    rc_tf, t_tf = resize_crop_transform(size), tensor_transform(mean, std)

    def prep(img: Image.Image, name: str | None = None):
        """(geometry, 224x224 uint8 RGB PIL, normalised tensor) of a PIL RGB image."""
        geom = resize_geometry(img.width, img.height, size)
        resized = rc_tf.transforms[0](img)
        assert resized.size == geom[0], (resized.size, geom)
        assert rc_tf.transforms[1](resized).tobytes() == resized.crop(
            (geom[1][0], geom[1][1], geom[1][0] + size, geom[1][1] + size)).tobytes()
        small = rc_tf(img)
        assert small.size == (size, size) and small.mode == "RGB"
        tensor = t_tf(small)
        if name is not None:
            path = pre_dir / f"{name}.png"
            small.save(path, optimize=True)
            again = t_tf(Image.open(path).convert("RGB"))  # what a PNG reader gets back
            assert torch.equal(again, tensor), name
        return geom, small, tensor

    images_doc = {}
    full_tensors = {}
    for name, img in make_images(args.repo).items():
        path = img_dir / f"{name}.png"
        img.save(path, optimize=True)
        rgb = Image.open(path).convert("RGB")
        if img.mode == "L":  # order-independence: resize on L == resize on the RGB copy
            assert np.array_equal(np.asarray(rc_tf(Image.open(path)).convert("RGB")),
                                  np.asarray(rc_tf(rgb)))
        (rw, rh), (left, top) = resize_geometry(rgb.width, rgb.height, size)
        _, small, tensor = prep(rgb, name)
        full_tensors[name] = tensor
        images_doc[name] = dict(
            file=f"images/{name}.png", size=[rgb.width, rgb.height], stored_mode=img.mode,
            resized=[rw, rh], crop_offset=[left, top], preprocessed=f"preprocessed/{name}.png",
            preprocessed_rgb_sha256=sha256_rgb(small))

    # Text side: open_clip token ids -> PyTorch text features.
    ids = torch.stack([torch.tensor(make_tokenizer.reference_ids(p)) for p in PHRASES])
    text_emb = model.get_text_features(input_ids=ids).pooler_output
    text_unit = F.normalize(text_emb, dim=-1)

    names = list(images_doc)
    full_batch = torch.stack([full_tensors[n] for n in names])
    full_emb = model.get_image_features(pixel_values=full_batch).pooler_output
    for n, e in zip(names, full_emb):
        images_doc[n]["image_embed"] = f32list(e)

    pyramid_doc, pyr_tensors = {}, {}
    for name in PYRAMID_IMAGES:
        rgb = Image.open(img_dir / f"{name}.png").convert("RGB")
        patches, tensors = [], []
        for p in pyramid_boxes(rgb.width, rgb.height, LEVELS):
            crop = rgb.crop(tuple(p["box"]))
            save_as = (f"{name}_L{p['level']}_p{p['index']}"
                       if (p["level"], p["index"]) in SAVED_PATCHES else None)
            (rw, rh), (left, top) = resize_geometry(crop.width, crop.height, size)
            _, small, tensor = prep(crop, save_as)
            p.update(size=[crop.width, crop.height], resized=[rw, rh], crop_offset=[left, top],
                     preprocessed_rgb_sha256=sha256_rgb(small))
            if save_as:
                p["preprocessed"] = f"preprocessed/{save_as}.png"
            patches.append(p)
            tensors.append(tensor)
        batch = torch.stack(tensors)
        emb = model.get_image_features(pixel_values=batch).pooler_output
        cos = F.normalize(emb, dim=-1) @ text_unit.T
        pyr_tensors[name] = batch
        pyramid_doc[name] = dict(patches=patches, image_embeds=f32list(emb), cosine=f32list(cos))
        pyramid_doc[name]["_emb"], pyramid_doc[name]["_cos"] = emb, cos

    gc_batch = torch.stack([full_tensors[n] for n in GRADCAM_IMAGES])
    gc_cos, gc_rel = gradcam_autograd(model, gc_batch, text_unit, grid)

    # ------------------------------------------------------------------ onnxruntime checks
    import onnxruntime as ort

    def sess(key):
        return ort.InferenceSession(str(args.model_dir / manifest[key]["file"]),
                                    providers=["CPUExecutionProvider"])

    diffs = {}
    img_s, txt_s, grd_s = sess("image"), sess("text"), sess("gradient")
    o_txt = txt_s.run(None, {manifest["text"]["input"]: ids.numpy()})[0]
    diffs["text_embeds"] = np.abs(o_txt - text_emb.numpy()).max()
    o_txt_unit = o_txt / np.linalg.norm(o_txt, axis=-1, keepdims=True)
    o_full = img_s.run(None, {manifest["image"]["input"]: full_batch.numpy()})[0]
    diffs["full-image embeds (6 images)"] = np.abs(o_full - full_emb.numpy()).max()
    for name in PYRAMID_IMAGES:
        o = img_s.run(None, {manifest["image"]["input"]: pyr_tensors[name].numpy()})[0]
        diffs[f"{name} patch embeds [21,D]"] = np.abs(o - pyramid_doc[name]["_emb"].numpy()).max()
        o_cos = (o / np.linalg.norm(o, axis=-1, keepdims=True)) @ o_txt_unit.T
        diffs[f"{name} patch cosine [21,C]"] = np.abs(o_cos - pyramid_doc[name]["_cos"].numpy()).max()
    g_cos, g_rel = grd_s.run(None, {manifest["gradient"]["image_input"]: gc_batch.numpy(),
                                    manifest["gradient"]["text_input"]: text_unit.numpy()})
    diffs["gradcam cosine [2,C]"] = np.abs(g_cos - gc_cos.numpy()).max()
    rel_max = float(gc_rel.abs().max())
    diffs["gradcam relevance [2,C,G,G] / max"] = np.abs(g_rel - gc_rel.numpy()).max() / rel_max
    # Also: ORT gradient graph fed with ORT text embeddings (the Rust pipeline's route).
    g_cos2, g_rel2 = grd_s.run(None, {manifest["gradient"]["image_input"]: gc_batch.numpy(),
                                      manifest["gradient"]["text_input"]: o_txt_unit.astype(np.float32)})
    diffs["gradcam cosine, ORT text in"] = np.abs(g_cos2 - gc_cos.numpy()).max()
    diffs["gradcam relevance / max, ORT text in"] = np.abs(g_rel2 - gc_rel.numpy()).max() / rel_max

    for d in pyramid_doc.values():
        del d["_emb"], d["_cos"]
    doc = {
        "about": ("PyTorch references for the Rust CLIP parity tests. Made by "
                  "scripts/clip/make_parity_fixtures.py; see README.md here for every field."),
        "model_dir": str(args.model_dir),
        "model_seed": seed,
        "float_format": ("every float is the exact float32 value written as the shortest "
                         "float64 repr; parse as f64 and cast to f32 (exact)"),
        "preprocessing": dict(
            steps=["PIL.Image.open(path).convert('RGB')",
                   "torchvision Resize(224, interpolation=BICUBIC) (Pillow bicubic; short side "
                   "to 224, long side int(224*long/short))",
                   "torchvision CenterCrop(224) (offset int(round((len-224)/2)), half to even)",
                   "ToTensor (/255)", "Normalize(mean, std)"],
            size=size, mean=mean, std=std),
        "phrases": PHRASES,
        "token_ids": ids.tolist(),
        "text_embeds": f32list(text_emb),
        "images": images_doc,
        "pyramid": dict(levels=LEVELS, images=pyramid_doc),
        "gradcam": dict(images=GRADCAM_IMAGES, grid=grid, cosine=f32list(gc_cos),
                        relevance=f32list(gc_rel), relevance_max=float(np.float32(rel_max))),
    }
    with open(args.out / "reference.json", "w") as f:
        json.dump(doc, f, indent=None, separators=(",", ":"))
        f.write("\n")

    worst = 0.0
    for k, v in diffs.items():
        print(f"max |ORT - PyTorch| {k}: {float(v):.3g}")
        worst = max(worst, float(v))
    for f in sorted(args.out.rglob("*.png")) + [args.out / "reference.json"]:
        print(f"{f}: {f.stat().st_size} bytes")
    if worst > args.tol:
        print(f"FAIL: {worst:.3g} > {args.tol}", file=sys.stderr)
        return 1
    print(f"OK: all within {args.tol}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
