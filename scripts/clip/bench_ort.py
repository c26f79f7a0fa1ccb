#!/usr/bin/env python3
"""Python onnxruntime peer benchmark of the patch-pyramid image scoring, one JSON line on stdout.

Per frame: cut the image into levels k = 1..L with n = 2^(k-1) patches per side (patch (r, c)
covers x in [floor(c*W/n), floor((c+1)*W/n)), same for y; 1 + 4 + 16 = 21 patches for L = 3),
preprocess each patch exactly as the parity fixtures do (PIL crop, torchvision Resize(224,
BICUBIC), CenterCrop(224), ToTensor, Normalize with the manifest's mean/std), then run one batch
through ``image.onnx``. After ``--warmup`` untimed frames, ``--reps`` frames are timed.

Output keys: ``frame_ms_median`` (preprocessing + inference, per frame), ``frame_ms_min``,
``infer_ms_median`` (the session.run of the batch), ``preprocess_ms_per_patch_median``
(preprocessing time of a frame / number of patches), plus the settings and versions.

Usage::

    python scripts/clip/bench_ort.py --model-dir tests/fixtures/clip-tiny \
        --image tests/fixtures/clip-parity/images/render_640x480.png --levels 3 --reps 20 --threads 2
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
import torchvision
from PIL import Image
from torchvision import transforms
from torchvision.transforms import InterpolationMode


def pyramid_boxes(w: int, h: int, levels: int):
    boxes = []
    for k in range(1, levels + 1):
        n = 2 ** (k - 1)
        for r in range(n):
            for c in range(n):
                boxes.append((c * w // n, r * h // n, (c + 1) * w // n, (r + 1) * h // n))
    return boxes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model-dir", type=Path, required=True)
    ap.add_argument("--image", type=Path, required=True)
    ap.add_argument("--levels", type=int, default=3)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2, help="onnxruntime intra_op_num_threads")
    ap.add_argument("--int8", action="store_true",
                    help="use the manifest's [int8] image_file instead of [image] file")
    args = ap.parse_args(argv)

    # Keep torch (used only for ToTensor/Normalize) from competing for cores.
    torch.set_num_threads(1)
    manifest = tomllib.loads((args.model_dir / "model.toml").read_text())
    im = manifest["image"]
    model_file = manifest["int8"]["image_file"] if args.int8 else im["file"]
    size = im["size"]
    tf = transforms.Compose([
        transforms.Resize(size, interpolation=InterpolationMode.BICUBIC),
        transforms.CenterCrop(size),
        transforms.ToTensor(),
        transforms.Normalize(im["mean"], im["std"]),
    ])

    so = ort.SessionOptions()
    so.intra_op_num_threads = args.threads
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(args.model_dir / model_file), so,
                                providers=["CPUExecutionProvider"])

    frame = Image.open(args.image).convert("RGB")
    boxes = pyramid_boxes(frame.width, frame.height, args.levels)

    def one_frame():
        t0 = time.perf_counter()
        batch = torch.stack([tf(frame.crop(b)) for b in boxes]).numpy()
        t1 = time.perf_counter()
        out = sess.run([im["output"]], {im["input"]: batch})[0]
        t2 = time.perf_counter()
        assert out.shape[0] == len(boxes)
        return t1 - t0, t2 - t1

    for _ in range(args.warmup):
        one_frame()
    pre, inf, tot = [], [], []
    for _ in range(args.reps):
        p, i = one_frame()
        pre.append(p)
        inf.append(i)
        tot.append(p + i)

    ms = 1000.0
    result = {
        "bench": "python-onnxruntime-pyramid",
        "model_dir": str(args.model_dir),
        "model_file": model_file,
        "image": str(args.image),
        "image_size": [frame.width, frame.height],
        "levels": args.levels,
        "patches": len(boxes),
        "threads": args.threads,
        "reps": args.reps,
        "warmup": args.warmup,
        "frame_ms_median": statistics.median(tot) * ms,
        "frame_ms_min": min(tot) * ms,
        "infer_ms_median": statistics.median(inf) * ms,
        "preprocess_ms_per_patch_median": statistics.median(pre) * ms / len(boxes),
        "onnxruntime": ort.__version__,
        "torchvision": torchvision.__version__,
        "pillow": Image.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
