#!/usr/bin/env python3
"""Evaluate an exported gamap model directory (ONNX Runtime, the shipped files) on a
`gamap sim dataset` folder, and optionally on fresh full renders preprocessed the way the Rust
side does it (Pillow BICUBIC resize of the short side + centre crop, not the dataset's box
filter).

    /work/pytools/bin/python scripts/train/eval_sim_clip.py --model models/sim-clip \
        --data /work/simdata/sim-eval-1000 --out /work/simdata/runs/sim-clip-v1/eval-1000.json \
        --render-check 40 --gamap target/release/gamap

`--render-check K`: for up to K views of the dataset that have a level-3 patch at least 20 %
chair backrest, renders the view again with `gamap sim render`, cuts that patch from the
640x480 RGB, preprocesses it like CLIP (torchvision rules, Pillow BICUBIC), and checks that
"backrest" scores above "screen" and "leaves". It also reports the cosine between that
embedding and the embedding of the dataset's box-filtered PNG of the same patch.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import train_sim_clip as tsc  # noqa: E402


class OrtModel:
    def __init__(self, model_dir: Path, threads: int = 2):
        import onnxruntime as ort

        self.manifest = tomllib.loads((model_dir / "model.toml").read_text())
        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        prov = ["CPUExecutionProvider"]
        self.img = ort.InferenceSession(str(model_dir / self.manifest["image"]["file"]), so, providers=prov)
        self.txt = ort.InferenceSession(str(model_dir / self.manifest["text"]["file"]), so, providers=prov)
        self.mean = np.array(self.manifest["image"]["mean"], np.float32)
        self.std = np.array(self.manifest["image"]["std"], np.float32)
        self.size = self.manifest["image"]["size"]
        from tokenizers import Tokenizer

        self.tok = Tokenizer.from_file(str(model_dir / self.manifest["text"]["tokenizer"]))

    def images(self, u8: np.ndarray, batch: int = 256) -> np.ndarray:
        out = []
        for i in range(0, len(u8), batch):
            x = (u8[i:i + batch].astype(np.float32) / 255.0 - self.mean) / self.std
            x = np.ascontiguousarray(x.transpose(0, 3, 1, 2))
            e = self.img.run(None, {self.manifest["image"]["input"]: x})[0]
            out.append(e / np.linalg.norm(e, axis=-1, keepdims=True))
        return np.concatenate(out)

    def texts(self, texts: list[str]) -> np.ndarray:
        ids = tsc.tokenize(self.tok, texts)
        e = self.txt.run(None, {self.manifest["text"]["input"]: ids})[0]
        return e / np.linalg.norm(e, axis=-1, keepdims=True)


def clip_preprocess_u8(patch, size: int):
    """torchvision Resize(size, BICUBIC) + CenterCrop(size) on a PIL image -> uint8 [S,S,3]."""
    from PIL import Image

    w, h = patch.size
    if w <= h:
        nw, nh = size, int(size * h / w)
    else:
        nw, nh = int(size * w / h), size
    r = patch.resize((nw, nh), Image.BICUBIC)
    left = int(round((nw - size) / 2.0))
    top = int(round((nh - size) / 2.0))
    return np.asarray(r.crop((left, top, left + size, top + size)).convert("RGB"))


def render_check(model: OrtModel, data: Path, records: list[dict], gamap: str, limit: int) -> dict:
    from PIL import Image

    views = {(v["house"], v["view"]): v for v in map(json.loads, (data / "views.jsonl").read_text().splitlines())}
    cands = {}
    for r in records:
        if r["level"] == 3 and r["object_parts"].get("chair/backrest", 0.0) >= 0.20:
            key = (r["house"], r["view"])
            if key not in cands or r["object_parts"]["chair/backrest"] > cands[key]["object_parts"]["chair/backrest"]:
                cands[key] = r
    picked = sorted(cands.values(), key=lambda r: (r["house"], r["view"]))[:limit]
    q = model.texts(["backrest", "screen", "leaves"])
    ok, sims, rows = 0, [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in picked:
            v = views[(r["house"], r["view"])]
            out = Path(tmp) / f"{r['house']}_{r['view']}"
            subprocess.run([gamap, "sim", "render", "--house", str(r["house"]), "--x", repr(v["x"]),
                            "--y", repr(v["y"]), "--yaw-deg", repr(v["yaw_deg"]), "--out", str(out)],
                           check=True, capture_output=True)
            frame = Image.open(out / "rgb.png").convert("RGB")
            x0, x1, y0, y1 = r["bounds"]
            u8 = clip_preprocess_u8(frame.crop((x0, y0, x1, y1)), model.size)
            e = model.images(u8[None])[0]
            box = model.images(np.asarray(Image.open(data / r["file"]).convert("RGB"))[None])[0]
            s = q @ e
            good = bool(s[0] > s[1] and s[0] > s[2])
            ok += good
            sims.append(float(e @ box))
            rows.append({"house": r["house"], "view": r["view"], "patch": r["patch"],
                         "x": v["x"], "y": v["y"], "yaw_deg": v["yaw_deg"],
                         "backrest_share": round(r["object_parts"]["chair/backrest"], 3),
                         "cos": {"backrest": round(float(s[0]), 4), "screen": round(float(s[1]), 4),
                                 "leaves": round(float(s[2]), 4)}, "pass": good})
    return {"views": len(picked), "pass": ok,
            "bicubic_vs_box_cosine_min": round(min(sims), 4) if sims else None,
            "bicubic_vs_box_cosine_mean": round(float(np.mean(sims)), 4) if sims else None,
            "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--render-check", type=int, default=0)
    ap.add_argument("--gamap", default="target/release/gamap")
    args = ap.parse_args(argv)

    model = OrtModel(args.model)
    records, images = tsc.load_dataset(args.data)
    res = tsc.evaluate_with(model.images, model.texts, records, images)
    if args.render_check:
        res["render_check"] = render_check(model, args.data, records, args.gamap, args.render_check)
    text = json.dumps(res, indent=1)
    if args.out:
        args.out.write_text(text + "\n")
    summary = {k: res[k] for k in ("patches", "mean_concept_auc", "top1_precision", "top1_by_level",
                                   "backrest_check")}
    print(json.dumps(summary, indent=1))
    print(json.dumps({c: {k: v for k, v in e.items() if k != "channels"} for c, e in res["goal_auc"].items()}, indent=1))
    print(json.dumps(res["heldout_sofa"], indent=1))
    if "render_check" in res:
        rc = res["render_check"]
        print(json.dumps({k: v for k, v in rc.items() if k != "rows"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
