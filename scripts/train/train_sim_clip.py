#!/usr/bin/env python3
"""Train sim-clip: a small image-text dual encoder on `gamap sim dataset` patches.

The caption rules live here and only here: the Rust side writes ground-truth label fractions
per patch (parts, categories, category/part pairs); `CONCEPTS` below turns them into captions.

Held-out category (zero-shot honesty): **sofa**. No caption contains "sofa" or "couch" (checked
at start-up, on the BPE ids). Sofa patches are captioned only with generic part names
("backrest", "seat", "cushion", "armrest", "leg", "upholstery") and affordances ("sitting",
"resting", "lounging", ...). The text encoder only knows the BPE tokens of its caption
vocabulary: every other token (the held-out names, template words such as "a photo of",
anything unseen) is *ignored*, so "sofa backrest" reads as "backrest" and "a photo of a sofa"
reads as the empty caption, which training asks to carry no information (the same probability
0.5 for every image). Categorical guidance on the held-out category is therefore uninformative
by construction; only parts and affordances can point at a sofa.

Model (see `SimClip`):
* image: 5-block CNN on S x S (S = 64) -> last conv feature map A [N, 4w, 8, 8] (w = 24: 96 channels) -> global
  average pool -> linear -> D = 128 (unnormalised). Grad-CAM is taken at A.
* text: CLIP BPE ids [N, 77] -> int64 lookup table (49408 entries) -> local ids (0 = ignored)
  -> token embedding; attention-weighted mean over the kept tokens (one learned scalar weight
  per token); a learned "empty" vector when no token is kept -> MLP -> D.
* loss: sigmoid (SigLIP-style) binary cross-entropy between every image of a batch and every
  concept, targets from the label fractions (positive above a threshold, negative below a
  lower one, ignored in between), logit = exp(t) * cos + b with learnable t and b; the empty
  caption has target 0.5 for every image. This handles the many true captions of one patch
  directly (multi-label), instead of sampling one positive per patch for InfoNCE.

Usage (from the repository root; see scripts/train/README.md):

    /work/pytools/bin/python scripts/train/train_sim_clip.py --data /work/simdata/sim-v1 \
        --out /work/simdata/runs/sim-clip-v1 --steps 1000
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

REPO = Path(__file__).resolve().parents[2]
TOKENIZER = REPO / "tests/fixtures/clip-tiny/tokenizer.json"
CONTEXT_LENGTH = 77
SOT_ID, EOT_ID, VOCAB_SIZE = 49406, 49407, 49408

# ----------------------------------------------------------------------------- caption rules
HELD_OUT_CATEGORIES = ["sofa"]
HELD_OUT_WORDS = ["sofa", "sofas", "couch", "couches", "settee", "loveseat"]

# Template words and other tokens the text encoder ignores (they carry no visual content).
STOP_WORDS = ["a", "an", "the", "of", "for", "to", "at", "on", "part", "photo", "picture",
              "some", "with", "in", "this", "is"]
TEMPLATES = ["{}", "a photo of a {}", "a {}", "the {}", "part of a {}", "a picture of the {}"]

# Thresholds on the share of the square image a concept covers.
POS_PART, NEG_PART = 0.03, 0.003      # parts, category/part pairs, structure
POS_CAT, NEG_CAT = 0.05, 0.005        # categories and affordances (whole objects)

# (key, kind, phrases, source). kind: structure | part | object_part | category | affordance.
# source: ("parts", [...]) part names; ("cats", [...]) categories; ("objparts", [...]) pairs
# "category/part". A concept's share = the sum of its sources' shares.
CONCEPTS = [
    # Structure: the negatives of object search.
    ("wall", "structure", ["wall", "a wall"], ("parts", ["wall"])),
    ("floor", "structure", ["the floor", "floor"], ("parts", ["floor"])),
    ("ceiling", "structure", ["a ceiling", "ceiling"], ("parts", ["ceiling"])),
    ("doorway", "structure", ["a doorway", "doorway"], ("cats", ["door_frame"])),
    ("baseboard", "structure", ["baseboard"], ("parts", ["baseboard"])),
    # Generic parts (the words GAMap's attribute lists use); shared across categories.
    ("seat", "part", ["seat"], ("parts", ["seat", "seat cushion", "toilet seat"])),
    ("backrest", "part", ["backrest", "a backrest"], ("parts", ["backrest", "back cushion"])),
    ("cushion", "part", ["cushion", "cushions"], ("parts", ["seat cushion", "back cushion"])),
    ("seat cushion", "part", ["seat cushion"], ("parts", ["seat cushion"])),
    ("back cushion", "part", ["back cushion"], ("parts", ["back cushion"])),
    ("armrest", "part", ["armrest", "armrests"], ("parts", ["armrest"])),
    ("leg", "part", ["leg", "legs"], ("parts", ["leg"])),
    ("upholstery", "part", ["upholstery"],
     ("objparts", ["sofa/seat cushion", "sofa/back cushion", "sofa/base", "sofa/armrest"])),
    ("mattress", "part", ["mattress"], ("parts", ["mattress"])),
    ("headboard", "part", ["headboard"], ("parts", ["headboard"])),
    ("footboard", "part", ["footboard"], ("parts", ["footboard"])),
    ("pillow", "part", ["pillow", "pillows"], ("parts", ["pillow"])),
    ("blanket", "part", ["blanket"], ("parts", ["blanket"])),
    ("frame", "part", ["frame", "bed frame"], ("parts", ["frame"])),
    ("bowl", "part", ["bowl"], ("parts", ["bowl"])),
    ("toilet seat", "part", ["toilet seat"], ("parts", ["toilet seat"])),
    ("lid", "part", ["lid"], ("parts", ["lid"])),
    ("tank", "part", ["tank"], ("parts", ["tank"])),
    ("screen", "part", ["screen", "display"], ("parts", ["screen"])),
    ("bezel", "part", ["bezel"], ("parts", ["bezel"])),
    ("stand", "part", ["stand"], ("parts", ["stand"])),
    ("pot", "part", ["pot", "flower pot"], ("parts", ["pot"])),
    ("soil", "part", ["soil"], ("parts", ["soil"])),
    ("stem", "part", ["stem", "branch"], ("parts", ["stem"])),
    ("leaves", "part", ["leaves", "leaf", "foliage"], ("parts", ["leaves"])),
    ("tabletop", "part", ["tabletop"], ("parts", ["tabletop"])),
    ("door", "part", ["door"], ("parts", ["door"])),
    ("drawer", "part", ["drawer", "drawers"], ("parts", ["drawer"])),
    ("handle", "part", ["handle"], ("parts", ["handle"])),
    ("basin", "part", ["basin"], ("parts", ["basin"])),
    ("faucet", "part", ["faucet", "tap"], ("parts", ["faucet"])),
    ("countertop", "part", ["countertop"], ("parts", ["countertop"])),
    ("tub", "part", ["tub"], ("parts", ["tub"])),
    ("shelf board", "part", ["shelf board"], ("parts", ["shelf board"])),
    ("lamp base", "part", ["lamp base"], ("parts", ["lamp base"])),
    ("pole", "part", ["pole"], ("parts", ["pole"])),
    ("shade", "part", ["lamp shade", "shade"], ("parts", ["shade"])),
    ("burner", "part", ["burner"], ("parts", ["burner"])),
    # Category/part pairs of the curated attribute lists (crates/gamap-perception/src/attributes/mod.rs), sofa excluded.
    ("chair backrest", "object_part", ["chair backrest"], ("objparts", ["chair/backrest"])),
    ("chair seat", "object_part", ["chair seat"], ("objparts", ["chair/seat"])),
    ("chair leg", "object_part", ["chair leg"], ("objparts", ["chair/leg"])),
    ("chair armrest", "object_part", ["chair armrest"], ("objparts", ["chair/armrest"])),
    ("bed mattress", "object_part", ["bed mattress"], ("objparts", ["bed/mattress"])),
    ("bed headboard", "object_part", ["bed headboard"], ("objparts", ["bed/headboard"])),
    ("bed pillow", "object_part", ["bed pillow"], ("objparts", ["bed/pillow"])),
    ("bed footboard", "object_part", ["bed footboard"], ("objparts", ["bed/footboard"])),
    ("bed frame", "object_part", ["bed frame"], ("objparts", ["bed/frame"])),
    ("toilet bowl", "object_part", ["toilet bowl"], ("objparts", ["toilet/bowl"])),
    ("toilet lid", "object_part", ["toilet lid"], ("objparts", ["toilet/lid"])),
    ("toilet tank", "object_part", ["toilet tank"], ("objparts", ["toilet/tank"])),
    ("tv screen", "object_part", ["tv screen", "monitor display"], ("objparts", ["tv_monitor/screen"])),
    ("tv bezel", "object_part", ["tv bezel"], ("objparts", ["tv_monitor/bezel"])),
    ("tv stand", "object_part", ["tv stand"], ("objparts", ["tv_monitor/stand"])),
    ("plant leaf", "object_part", ["plant leaf", "plant leaves"], ("objparts", ["plant/leaves"])),
    ("plant stem", "object_part", ["plant stem", "plant branch"], ("objparts", ["plant/stem"])),
    ("plant pot", "object_part", ["plant pot"], ("objparts", ["plant/pot"])),
    # Category names (never the held-out one).
    ("chair", "category", ["chair", "chairs"], ("cats", ["chair"])),
    ("bed", "category", ["bed"], ("cats", ["bed"])),
    ("plant", "category", ["plant", "potted plant", "houseplant"], ("cats", ["plant"])),
    ("toilet", "category", ["toilet"], ("cats", ["toilet"])),
    ("tv", "category", ["tv", "television", "monitor", "tv monitor"], ("cats", ["tv_monitor"])),
    ("table", "category", ["table"], ("cats", ["table"])),
    ("cabinet", "category", ["cabinet"], ("cats", ["cabinet"])),
    ("sink", "category", ["sink"], ("cats", ["sink"])),
    ("bathtub", "category", ["bathtub"], ("cats", ["bathtub"])),
    ("shelf", "category", ["shelf", "bookshelf"], ("cats", ["shelf"])),
    ("lamp", "category", ["lamp"], ("cats", ["lamp"])),
    ("counter", "category", ["counter", "kitchen counter"], ("cats", ["counter"])),
    ("refrigerator", "category", ["refrigerator", "fridge"], ("cats", ["refrigerator"])),
    ("stove", "category", ["stove"], ("cats", ["stove"])),
    ("desk", "category", ["desk"], ("cats", ["desk"])),
    ("nightstand", "category", ["nightstand"], ("cats", ["nightstand"])),
    ("wardrobe", "category", ["wardrobe"], ("cats", ["wardrobe"])),
    ("media console", "category", ["media console"], ("cats", ["tv_stand"])),
    ("rug", "category", ["rug", "carpet"], ("cats", ["rug"])),
    # Affordances (the curated lists plus the oracle scorer's common-sense mapping,
    # crates/gamap-perception/src/perception/oracle.rs): which categories afford them.
    ("sitting", "affordance", ["sitting", "for sitting"], ("cats", ["chair", "sofa"])),
    ("resting", "affordance", ["resting", "relaxing"], ("cats", ["chair", "sofa", "bed"])),
    ("lounging", "affordance", ["lounging"], ("cats", ["sofa"])),
    ("lying", "affordance", ["lying", "lying down"], ("cats", ["bed", "sofa"])),
    ("sleeping", "affordance", ["sleeping", "napping"], ("cats", ["bed", "sofa"])),
    ("working", "affordance", ["working at a desk"], ("cats", ["chair", "desk"])),
    ("defecating", "affordance", ["defecating", "urinating"], ("cats", ["toilet"])),
    ("flushing", "affordance", ["flushing"], ("cats", ["toilet"])),
    ("watching", "affordance", ["watching", "entertainment"], ("cats", ["tv_monitor"])),
    ("displaying", "affordance", ["displaying"], ("cats", ["tv_monitor"])),
    ("decorating", "affordance", ["decorating"], ("cats", ["plant"])),
    ("watering", "affordance", ["watering", "growing"], ("cats", ["plant"])),
]

# The agent's curated attribute channels (crates/gamap-perception/src/attributes/mod.rs; N_a = 1 affordance, N_g = 3
# parts, the paper's default) and the categorical prompt, for the categorical-vs-GA report.
GA_CHANNELS = {
    "chair": ["sitting", "chair backrest", "chair seat", "chair leg"],
    "sofa": ["sitting", "sofa backrest", "sofa cushion", "sofa armrest"],
    "bed": ["sleeping", "bed mattress", "bed headboard", "bed pillow"],
    "toilet": ["defecating", "toilet bowl", "toilet seat", "toilet lid"],
    "tv_monitor": ["watching", "tv screen", "tv bezel", "tv stand"],
    "plant": ["decorating", "plant leaf", "plant stem", "plant pot"],
}
CATEGORICAL_PROMPT = {"chair": "chair", "sofa": "sofa", "bed": "bed", "toilet": "toilet",
                      "tv_monitor": "tv monitor", "plant": "plant"}


def concept_thresholds(kind: str) -> tuple[float, float]:
    return (POS_CAT, NEG_CAT) if kind in ("category", "affordance") else (POS_PART, NEG_PART)


def concept_share(record: dict, source) -> float:
    field, names = source
    table = {"parts": record["parts"], "cats": record["categories"],
             "objparts": record["object_parts"]}[field]
    return float(sum(table.get(n, 0.0) for n in names))


def targets_for(records: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """[N, K] shares and targets (1 positive, 0 negative, -1 ignored) for every concept."""
    shares = np.zeros((len(records), len(CONCEPTS)), np.float32)
    for i, r in enumerate(records):
        for k, (_, _, _, src) in enumerate(CONCEPTS):
            shares[i, k] = concept_share(r, src)
    pos = np.array([concept_thresholds(c[1])[0] for c in CONCEPTS], np.float32)
    neg = np.array([concept_thresholds(c[1])[1] for c in CONCEPTS], np.float32)
    t = np.full(shares.shape, -1, np.int8)
    t[shares >= pos] = 1
    t[shares < neg] = 0
    return shares, t


# ----------------------------------------------------------------------------- tokens
def load_tokenizer():
    from tokenizers import Tokenizer

    return Tokenizer.from_file(str(TOKENIZER))


def tokenize(tok, texts: list[str]) -> np.ndarray:
    """CLIP ids exactly as the Rust side assembles them: sot + body + eot, cut to 77 with the
    last id forced to eot, padded with 0."""
    out = np.zeros((len(texts), CONTEXT_LENGTH), np.int64)
    for i, t in enumerate(texts):
        ids = [SOT_ID] + tok.encode(t, add_special_tokens=False).ids + [EOT_ID]
        if len(ids) > CONTEXT_LENGTH:
            ids = ids[:CONTEXT_LENGTH]
            ids[-1] = EOT_ID
        out[i, : len(ids)] = ids
    return out


def build_vocab(tok) -> tuple[list[int], np.ndarray]:
    """The BPE ids of every caption phrase minus stop words and specials, and the 49408-entry
    table mapping a CLIP id to a local id (0 = ignored)."""
    stop = set()
    for w in STOP_WORDS:
        stop.update(tok.encode(w, add_special_tokens=False).ids)
    # Held-out words that are one BPE token must not be in the vocabulary (multi-token ones,
    # e.g. "love"+"seat", share pieces with real part words; the word check below covers them).
    held = set()
    for w in HELD_OUT_WORDS:
        ids_w = tok.encode(w, add_special_tokens=False).ids
        if len(ids_w) == 1:
            held.update(ids_w)
    ids = set()
    for _, _, phrases, _ in CONCEPTS:
        for p in phrases:
            words = p.lower().split()
            assert not set(words) & set(HELD_OUT_WORDS), f"held-out word in caption {p!r}"
            ids.update(tok.encode(p, add_special_tokens=False).ids)
    ids -= stop
    ids -= {0, SOT_ID, EOT_ID}
    leaked = ids & held
    assert not leaked, f"held-out tokens {leaked} would be in the vocabulary"
    vocab = sorted(ids)
    table = np.zeros(VOCAB_SIZE, np.int64)
    for j, i in enumerate(vocab):
        table[i] = j + 1
    return vocab, table


# ----------------------------------------------------------------------------- model
def conv_bn(i: int, o: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(i, o, 3, stride, 1, bias=False), nn.BatchNorm2d(o),
                         nn.ReLU(inplace=False))


class Residual(nn.Module):
    def __init__(self, c: int):
        super().__init__()
        self.conv = nn.Conv2d(c, c, 3, 1, 1, bias=False)
        self.bn = nn.BatchNorm2d(c)

    def forward(self, x):
        return F.relu(x + self.bn(self.conv(x)))


class ImageTower(nn.Module):
    """S x S -> A [N, C, S/8, S/8] (the Grad-CAM layer) -> GAP -> linear -> D."""

    def __init__(self, dim: int, width: int = 24, blocks: int = 1):
        super().__init__()
        w = width
        # `blocks` residual blocks at the last (S/8) stage: capacity where it is cheapest.
        self.features = nn.Sequential(
            conv_bn(3, w, 2), conv_bn(w, 2 * w, 2), Residual(2 * w),
            conv_bn(2 * w, 4 * w, 2), *[Residual(4 * w) for _ in range(blocks)])
        self.proj = nn.Linear(4 * w, dim)

    def feature_map(self, x):
        return self.features(x)

    def head(self, a):
        return self.proj(a.mean(dim=(2, 3)))

    def forward(self, x):
        return self.head(self.feature_map(x))


class TextTower(nn.Module):
    """CLIP ids -> local ids via an int64 table -> attention-weighted bag of tokens -> MLP."""

    def __init__(self, table: np.ndarray, n_tokens: int, dim: int, width: int = 96):
        super().__init__()
        self.register_buffer("table", torch.from_numpy(table.astype(np.int64)))
        self.emb = nn.Embedding(n_tokens + 1, width)
        self.weight = nn.Embedding(n_tokens + 1, 1)
        nn.init.zeros_(self.weight.weight)
        nn.init.normal_(self.emb.weight, std=0.5)
        self.empty = nn.Parameter(torch.zeros(width))
        self.mlp = nn.Sequential(nn.Linear(width, 2 * width), nn.GELU(), nn.Linear(2 * width, dim))

    def forward(self, input_ids):
        local = self.table[input_ids]                      # [N, 77]
        keep = local > 0
        w = self.weight(local).squeeze(-1)                 # [N, 77]
        w = torch.where(keep, w, torch.full_like(w, -1e4))
        a = torch.softmax(w, dim=-1)
        pooled = (a.unsqueeze(-1) * self.emb(local)).sum(1)
        has = keep.any(dim=-1, keepdim=True)
        pooled = torch.where(has, pooled, self.empty.unsqueeze(0).expand_as(pooled))
        return self.mlp(pooled)


class SimClip(nn.Module):
    def __init__(self, table: np.ndarray, n_tokens: int, dim: int = 128, width: int = 24,
                 blocks: int = 1):
        super().__init__()
        self.image = ImageTower(dim, width, blocks)
        self.text = TextTower(table, n_tokens, dim)
        self.log_scale = nn.Parameter(torch.tensor(math.log(10.0)))
        self.bias = nn.Parameter(torch.tensor(-4.0))


# ----------------------------------------------------------------------------- data
def load_dataset(data: Path) -> tuple[list[dict], np.ndarray]:
    """Patch records and their images as uint8 [N, S, S, 3] (cached next to the data)."""
    from PIL import Image

    records = [json.loads(l) for l in (data / "patches.jsonl").read_text().splitlines()]
    cache = data / "images_u8.npy"
    if cache.exists():
        images = np.load(cache, mmap_mode=None)
        if len(images) == len(records):
            return records, images
    first = np.asarray(Image.open(data / records[0]["file"]).convert("RGB"))
    images = np.empty((len(records),) + first.shape, np.uint8)
    t = time.time()
    for i, r in enumerate(records):
        images[i] = np.asarray(Image.open(data / r["file"]).convert("RGB"))
        if i % 10000 == 0:
            print(f"  loaded {i}/{len(records)} images, {time.time() - t:.0f} s", flush=True)
    np.save(cache, images)
    return records, images


def parse_range(s: str) -> range:
    a, b = s.split("..")
    return range(int(a), int(b))


def to_input(batch_u8: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    x = batch_u8.permute(0, 3, 1, 2).float() / 255.0
    return (x - mean.view(1, 3, 1, 1)) / std.view(1, 3, 1, 1)


# ----------------------------------------------------------------------------- evaluation
def auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """ROC AUC (Mann-Whitney, ties averaged); nan without both classes."""
    pos, neg = int(labels.sum()), int((~labels).sum())
    if pos == 0 or neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(len(scores), np.float64)
    s = scores[order]
    i = 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2.0 + 1
        i = j + 1
    return float((ranks[labels].sum() - pos * (pos + 1) / 2) / (pos * neg))


@torch.no_grad()
def embed_images(model, images_u8: np.ndarray, mean, std, batch: int = 512) -> torch.Tensor:
    model.eval()
    out = []
    for i in range(0, len(images_u8), batch):
        x = to_input(torch.from_numpy(images_u8[i:i + batch]), mean, std)
        out.append(F.normalize(model.image(x), dim=-1))
    return torch.cat(out)


@torch.no_grad()
def embed_texts(model, tok, texts: list[str]) -> torch.Tensor:
    model.eval()
    return F.normalize(model.text(torch.from_numpy(tokenize(tok, texts))), dim=-1)


def evaluate(model, tok, records, images, mean, std) -> dict:
    """Held-out metrics of a PyTorch model (see `evaluate_with`)."""
    return evaluate_with(lambda u8: embed_images(model, u8, mean, std),
                         lambda texts: embed_texts(model, tok, texts), records, images)


def evaluate_with(image_fn, text_fn, records, images) -> dict:
    """Held-out metrics: per-concept AUC, top-1 retrieval, categorical vs GA per goal.
    `image_fn(uint8 [N,S,S,3])` and `text_fn(list of str)` return L2-normalised embeddings."""
    shares, t = targets_for(records)
    img = torch.as_tensor(image_fn(images))
    phrases = [c[2][0] for c in CONCEPTS]
    txt = torch.as_tensor(text_fn(phrases))
    cos = (img @ txt.T).numpy()
    res: dict = {"patches": len(records)}
    per = {}
    for k, c in enumerate(CONCEPTS):
        valid = t[:, k] >= 0
        lab = t[valid, k] == 1
        if lab.sum() >= 10:
            per[c[0]] = {"auc": round(auc(cos[valid, k], lab), 4), "positives": int(lab.sum())}
    res["concept_auc"] = per
    res["mean_concept_auc"] = round(float(np.mean([v["auc"] for v in per.values()])), 4)
    # Top-1 retrieval over all concepts, for patches with at least one positive.
    has = (t == 1).any(1)
    top = cos.argmax(1)
    res["top1_precision"] = round(float((t[np.arange(len(t)), top] == 1)[has].mean()), 4)
    res["top1_patches"] = int(has.sum())
    # Same with templates: "a photo of a {}" must give the same embedding (ignored tokens).
    txt_t = torch.as_tensor(text_fn([f"a photo of a {p}" for p in phrases]))
    res["template_max_abs_diff"] = float((txt_t - txt).abs().max())
    # Categorical vs GA guidance per goal category: AUC of the patch score for patches where
    # the category covers >= 10 % of the image against those where it is absent.
    goal = {}
    for cat, channels in GA_CHANNELS.items():
        frac = np.array([r["categories"].get(cat, 0.0) for r in records])
        lab_mask = (frac >= 0.10) | (frac == 0.0)
        lab = frac[lab_mask] >= 0.10
        ch = torch.as_tensor(text_fn(channels))
        ga = (img @ ch.T).numpy().mean(1)
        catq = torch.as_tensor(text_fn([CATEGORICAL_PROMPT[cat], f"a photo of a {CATEGORICAL_PROMPT[cat]}"]))
        cat_s = (img @ catq.T).numpy()
        entry = {
            "positives": int(lab.sum()),
            "categorical_auc": round(auc(cat_s[lab_mask, 0], lab), 4),
            "categorical_photo_auc": round(auc(cat_s[lab_mask, 1], lab), 4),
            "ga_mean_auc": round(auc(ga[lab_mask], lab), 4),
            "channels": {},
        }
        for j, name in enumerate(channels):
            entry["channels"][name] = round(auc((img @ ch[j:j + 1].T).numpy()[lab_mask, 0], lab), 4)
        goal[cat] = entry
    res["goal_auc"] = goal
    # Held-out sofa in detail, also against non-sofa patches without chairs (chairs share
    # "backrest" / "seat" / "sitting" truthfully).
    sofa = np.array([r["categories"].get("sofa", 0.0) for r in records])
    chair = np.array([r["categories"].get("chair", 0.0) for r in records])
    queries = ["sitting", "backrest", "cushion", "seat cushion", "back cushion", "armrest",
               "upholstery", "lounging", "sofa backrest", "sofa cushion", "sofa armrest",
               "sofa", "a photo of a sofa", "couch", "chair", "bed"]
    q = torch.as_tensor(text_fn(queries))
    qs = (img @ q.T).numpy()
    detail = {}
    for name, neg in [("vs_all_non_sofa", sofa == 0.0), ("vs_non_sofa_non_chair", (sofa == 0.0) & (chair == 0.0))]:
        mask = (sofa >= 0.10) | neg
        lab = sofa[mask] >= 0.10
        detail[name] = {qq: round(auc(qs[mask, j], lab), 4) for j, qq in enumerate(queries)}
        detail[name]["_positives"] = int(lab.sum())
        detail[name]["_negatives"] = int((~lab).sum())
    res["heldout_sofa"] = detail
    # The acceptance check on every patch whose image is >= 20 % chair backrest:
    # "backrest" must score above "screen" and "leaves".
    bq = torch.as_tensor(text_fn(["backrest", "screen", "leaves"]))
    bs = (img @ bq.T).numpy()
    br = np.array([r["object_parts"].get("chair/backrest", 0.0) for r in records]) >= 0.20
    res["backrest_check"] = {
        "patches": int(br.sum()),
        "backrest_above_screen_and_leaves": round(float(((bs[:, 0] > bs[:, 1]) & (bs[:, 0] > bs[:, 2]))[br].mean()), 4)
        if br.any() else None,
    }
    # By level (top-1 precision).
    lv = np.array([r["level"] for r in records])
    res["top1_by_level"] = {int(l): round(float((t[np.arange(len(t)), top] == 1)[has & (lv == l)].mean()), 4)
                            for l in sorted(set(lv.tolist()))}
    return res


# ----------------------------------------------------------------------------- training
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="gamap sim dataset output folder")
    ap.add_argument("--out", type=Path, required=True, help="run folder (checkpoint, metrics)")
    ap.add_argument("--val-houses", default="370..400", help="held-out houses START..END")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=96)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--weight-decay", type=float, default=0.02)
    ap.add_argument("--width", type=int, default=24, help="CNN base width")
    ap.add_argument("--blocks", type=int, default=1,
                    help="residual blocks at the last (S/8) stage of the CNN")
    ap.add_argument("--dim", type=int, default=128, help="embedding dimension D")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--exclude-heldout-images", action="store_true",
                    help="strict variant: drop every training patch showing the held-out category")
    ap.add_argument("--structure-weight", type=float, default=0.35,
                    help="relative draw weight of patches showing no object")
    ap.add_argument("--eval-every", type=int, default=0, help="quick held-out eval every N steps")
    ap.add_argument("--checkpoint-every", type=int, default=100,
                    help="save the resumable training state (OUT/resume.pt) every N steps")
    ap.add_argument("--restart", action="store_true",
                    help="ignore OUT/resume.pt and train from step 0")
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    records, images = load_dataset(args.data)
    print(f"{len(records)} patches loaded in {time.time() - t0:.0f} s", flush=True)
    val_range = parse_range(args.val_houses)
    is_val = np.array([r["house"] in val_range for r in records])
    train_idx = np.flatnonzero(~is_val)
    if args.exclude_heldout_images:
        shows = np.array([any(r["categories"].get(c, 0.0) > 0 for c in HELD_OUT_CATEGORIES)
                          for r in records])
        train_idx = np.flatnonzero(~is_val & ~shows)
    val_idx = np.flatnonzero(is_val)
    print(f"train {len(train_idx)} patches, val {len(val_idx)} patches "
          f"(houses {val_range.start}..{val_range.stop})", flush=True)

    tok = load_tokenizer()
    vocab, table = build_vocab(tok)
    print(f"text vocabulary: {len(vocab)} BPE tokens", flush=True)
    _, targets = targets_for(records)
    targets_t = torch.from_numpy(targets.astype(np.int64))

    # Normalisation statistics from the training images.
    sample = images[rng.choice(train_idx, min(5000, len(train_idx)), replace=False)].astype(np.float64) / 255
    mean = torch.tensor(sample.mean((0, 1, 2)), dtype=torch.float32)
    std = torch.tensor(sample.std((0, 1, 2)), dtype=torch.float32)
    print(f"mean {mean.tolist()} std {std.tolist()}", flush=True)

    # Positive weights from training frequencies (rare parts count more), clipped.
    tr = targets[train_idx]
    n_pos = (tr == 1).sum(0).astype(np.float64)
    n_neg = (tr == 0).sum(0).astype(np.float64)
    pos_w = torch.tensor(np.clip(np.sqrt(n_neg / np.maximum(n_pos, 1)), 1, 20), dtype=torch.float32)
    stats = {c[0]: {"train_pos": int(n_pos[k]), "train_neg": int(n_neg[k])} for k, c in enumerate(CONCEPTS)}

    model = SimClip(table, len(vocab), args.dim, args.width, args.blocks)
    n_params = sum(p.numel() for p in model.parameters())
    print(f"model: {n_params} parameters", flush=True)
    decay, no_decay = [], []
    for n, p in model.named_parameters():
        (no_decay if p.ndim <= 1 or "emb" in n or "weight.weight" in n else decay).append(p)
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": args.weight_decay},
                             {"params": no_decay, "weight_decay": 0.0}], lr=args.lr)
    warm = max(1, args.steps // 30)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: min(1.0, (s + 1) / warm) * 0.5 * (1 + math.cos(math.pi * min(1.0, s / args.steps))))

    # Every phrase of every concept, tokenised once; one random phrase + template per step.
    phrase_ids = []
    for _, _, phrases, _ in CONCEPTS:
        texts = [tpl.format(p) for p in phrases for tpl in TEMPLATES]
        phrase_ids.append(torch.from_numpy(tokenize(tok, texts)))
    # Captions without a known token (all read as the empty caption).
    empty_ids = torch.from_numpy(tokenize(tok, ["", "a photo of a", "the", "a picture of the"]))

    # Sampling: patches showing only structure (walls, floor, ceiling, doorways) are drawn
    # with a lower weight so the short CPU budget goes to objects and their parts.
    structure = {"wall", "floor", "ceiling", "door_frame"}
    obj = np.array([any(v >= POS_CAT for c, v in records[i]["categories"].items() if c not in structure)
                    for i in train_idx])
    p_draw = np.where(obj, 1.0, args.structure_weight)
    p_draw /= p_draw.sum()
    print(f"{obj.mean():.1%} of training patches show an object (>= {POS_CAT:.0%}); "
          f"structure-only patches drawn with weight {args.structure_weight}", flush=True)

    log = []
    order = rng.choice(train_idx, size=len(train_idx), p=p_draw)
    pos = 0
    start_step, done_s = 0, 0.0
    resume_path = args.out / "resume.pt"
    # What must match for a saved state to continue this run (everything that shapes it).
    run_key = {k: str(v) for k, v in vars(args).items()
               if k not in ("out", "threads", "eval_every", "checkpoint_every", "restart")}
    if resume_path.exists() and not args.restart:
        state = torch.load(resume_path, weights_only=False)
        if state["run_key"] != run_key:
            diff = sorted(k for k in run_key if state["run_key"].get(k) != run_key[k])
            print(f"error: {resume_path} was saved by a run with other settings ({', '.join(diff)}): "
                  "pass the same arguments to resume it, or --restart to train from step 0",
                  file=sys.stderr)
            return 2
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        rng.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
        order, pos, log = state["order"], state["pos"], state["log"]
        start_step, done_s = state["step"], state["elapsed_s"]
        print(f"resumed from {resume_path} at step {start_step} ({done_s:.0f} s trained before)",
              flush=True)

    def save_state(next_step: int, elapsed: float) -> None:
        tmp = resume_path.with_suffix(".tmp")
        torch.save({"run_key": run_key, "step": next_step, "elapsed_s": elapsed,
                    "model": model.state_dict(), "opt": opt.state_dict(),
                    "sched": sched.state_dict(), "numpy_rng": rng.bit_generator.state,
                    "torch_rng": torch.get_rng_state(), "order": order, "pos": pos,
                    "log": log}, tmp)
        os.replace(tmp, resume_path)  # atomic: an interrupted save keeps the previous state

    t_train = time.time() - done_s
    model.train()
    for step in range(start_step, args.steps):
        if pos + args.batch > len(order):
            order, pos = rng.choice(train_idx, size=len(train_idx), p=p_draw), 0
        idx = order[pos:pos + args.batch]
        pos += args.batch
        xb = torch.from_numpy(images[idx])
        if True:  # horizontal flip augmentation (labels are left/right symmetric)
            flip = torch.from_numpy(rng.random(len(idx)) < 0.5)
            xb = torch.where(flip.view(-1, 1, 1, 1), xb.flip(2), xb)
        x = to_input(xb, mean, std)
        # Small brightness/contrast jitter.
        g = torch.from_numpy(rng.uniform(0.9, 1.1, (len(idx), 1, 1, 1)).astype(np.float32))
        x = x * g
        tgt = targets_t[idx]                                           # [B, K]
        choice = [ids[rng.integers(len(ids))] for ids in phrase_ids]
        text_ids = torch.stack(choice + [empty_ids[rng.integers(len(empty_ids))]])
        img = F.normalize(model.image(x), dim=-1)
        txt = F.normalize(model.text(text_ids), dim=-1)
        logits = model.log_scale.exp() * img @ txt.T + model.bias       # [B, K+1]
        lk, le = logits[:, :-1], logits[:, -1]
        valid = (tgt >= 0).float()
        y = (tgt == 1).float()
        w = valid * torch.where(y > 0, pos_w.view(1, -1), torch.ones_like(y))
        bce = F.binary_cross_entropy_with_logits(lk, y, weight=w, reduction="sum") / valid.sum().clamp(min=1)
        empty = F.binary_cross_entropy_with_logits(le, torch.full_like(le, 0.5))
        loss = bce + 0.1 * empty
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        with torch.no_grad():
            model.log_scale.clamp_(max=math.log(100.0))
        if step % 50 == 0 or step == args.steps - 1:
            el = time.time() - t_train
            eta = el / (step + 1) * (args.steps - step - 1)
            entry = {"step": step, "loss": round(loss.item(), 4), "bce": round(bce.item(), 4),
                     "empty": round(empty.item(), 4), "scale": round(model.log_scale.exp().item(), 3),
                     "bias": round(model.bias.item(), 3), "elapsed_s": round(el, 1)}
            log.append(entry)
            print(f"step {step}/{args.steps} loss {entry['loss']} bce {entry['bce']} "
                  f"empty {entry['empty']} scale {entry['scale']} bias {entry['bias']} "
                  f"{el:.0f} s, eta {eta:.0f} s", flush=True)
        if args.eval_every and step > 0 and step % args.eval_every == 0:
            sub = val_idx[:: max(1, len(val_idx) // 2000)]
            m = evaluate(model, tok, [records[i] for i in sub], images[sub], mean, std)
            print(f"  eval: mean concept AUC {m['mean_concept_auc']} top1 {m['top1_precision']}", flush=True)
            model.train()
        if args.checkpoint_every and (step + 1) % args.checkpoint_every == 0 and step + 1 < args.steps:
            save_state(step + 1, time.time() - t_train)
    train_s = time.time() - t_train
    print(f"trained {args.steps} steps in {train_s:.0f} s", flush=True)

    model.eval()
    ckpt = {
        "state_dict": model.state_dict(),
        "vocab": vocab,
        "table": table,
        "mean": mean.tolist(),
        "std": std.tolist(),
        "size": int(images.shape[1]),
        "dim": args.dim,
        "width": args.width,
        "blocks": args.blocks,
        "grid": int(images.shape[1]) // 8,
        "args": {k: str(v) for k, v in vars(args).items()},
        "concepts": [c[0] for c in CONCEPTS],
        "train_seconds": train_s,
    }
    torch.save(ckpt, args.out / "ckpt.pt")
    t_eval = time.time()
    metrics = evaluate(model, tok, [records[i] for i in val_idx], images[val_idx], mean, std)
    metrics["eval_seconds"] = round(time.time() - t_eval, 1)
    metrics["train_seconds"] = round(train_s, 1)
    metrics["train_patches"] = int(len(train_idx))
    metrics["steps"] = args.steps
    metrics["batch"] = args.batch
    metrics["parameters"] = n_params
    metrics["vocab_tokens"] = len(vocab)
    metrics["torch"] = torch.__version__
    metrics["threads"] = args.threads
    metrics["command"] = "scripts/train/train_sim_clip.py " + " ".join(sys.argv[1:] if argv is None else argv)
    metrics["concept_stats"] = stats
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    (args.out / "train_log.json").write_text(json.dumps(log, indent=1) + "\n")
    resume_path.unlink(missing_ok=True)  # the run is complete: a rerun starts afresh
    print(json.dumps({k: metrics[k] for k in ("mean_concept_auc", "top1_precision", "top1_by_level")}))
    print(json.dumps(metrics["goal_auc"], indent=1))
    print(json.dumps(metrics["heldout_sofa"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
