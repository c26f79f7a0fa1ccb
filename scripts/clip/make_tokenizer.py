#!/usr/bin/env python3
"""Build a HuggingFace ``tokenizer.json`` equivalent to open_clip's ``SimpleTokenizer``.

The vocabulary and merges come from ``bpe_simple_vocab_16e6.txt.gz`` shipped inside the
``open_clip_torch`` package (OpenAI CLIP's BPE, MIT licence). The result is meant to be loaded
by the Rust ``tokenizers`` crate (0.23); encoding *without* special tokens and assembling
``[49406, body[:75]..., 49407, 0...]`` (length 77) gives the ids of ``open_clip.tokenize``.

Pipeline (mirrors ``SimpleTokenizer.encode`` with ``clean='lower'``):

* normalizer: the deterministic per-character parts of ``ftfy.fix_text`` (C1 controls read as
  Windows-1252, Latin ligatures, full/half-width forms, curly quotes), ANSI terminal escapes and
  control characters removed, NFC, Python ``str.split()`` whitespace collapsed to one space,
  strip, lowercase;
* pre-tokenizer: the CLIP regex split (case-insensitive), then ByteLevel without its own regex;
* model: BPE with merges, ``</w>`` end-of-word suffix;
* specials ``<|startoftext|>`` = 49406 and ``<|endoftext|>`` = 49407, no post-processor, no
  padding or truncation.

Not reproduced (content-dependent, see README): ftfy's mojibake repair (``fix_encoding``) and
HTML entity unescaping (``&amp;`` etc.).

Usage::

    python scripts/clip/make_tokenizer.py \
        --out tests/fixtures/clip-tiny/tokenizer.json \
        --tokens-fixture tests/fixtures/clip-parity/tokens.json [--sweep]
"""
from __future__ import annotations

import argparse
import gzip
import json
import sys
import unicodedata
from collections import defaultdict
from pathlib import Path

import open_clip
from open_clip.tokenizer import SimpleTokenizer, bytes_to_unicode, default_bpe
from tokenizers import Regex, Tokenizer, decoders, models, normalizers, pre_tokenizers
from tokenizers import AddedToken

CONTEXT_LENGTH = 77
SOT_ID = 49406
EOT_ID = 49407
SOT = "<|startoftext|>"
EOT = "<|endoftext|>"

# open_clip's regex without its special-token alternatives (those are handled as added tokens).
CLIP_SPLIT = r"""(?i)<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+"""

# Characters for which Python's str.isspace() is true (what str.split() splits on).
PY_WHITESPACE = "".join(chr(c) for c in range(0x110000) if chr(c).isspace())

# ftfy.fixes.ANSI_RE
ANSI_ESCAPE = r"\x{1b}\[(?:\d|;)*[a-zA-Z]"

PHRASES = [
    "chair backrest",
    "sitting",
    "tv screen",
    "a photo of a sofa.",
    "chair seat",
    "chair leg",
    "a photo of a chair.",
    "it's a chair, isn't it?!",
    "TV/monitor",
    "café crème",
    "naïve Zoë",
    "Ångström",
    "room 101, 3.14 m",
    "  Chair   LEG  ",
    "\tbed\n\nSHEET\u00a0pillow ",
    "椅子 🪑",
    "",
    "I'LL say we'd've THEY'RE you're",
    "“curly quotes” and ‘single’ — dash…",
    "ＦＵＬＬＷＩＤＴＨ　ｔｅｘｔ１２３",
    "ﬁne ﬂoor",
    "toilet/sink/bathtub 50% off #1 @home",
    "ḱṓśṃé ñ ü ß İstanbul",
    "日本語のテキストとｶﾀｶﾅ",
    "👍🏽 family 👨‍👩‍👧 flags 🇩🇪",
    ("a very long description of a living room with a grey sofa, a wooden coffee table, "
     "a flat television on a low cabinet, two chairs with tall backrests, a potted plant "
     "near the window, a rug, some books on a shelf, a lamp, curtains, and a picture frame "
     "hanging on the wall above the fireplace, while in the kitchen next door there is a "
     "refrigerator, an oven, a sink with a dripping tap and a small round dining table with "
     "four chairs around it"),
    " ".join(f"word{i}" for i in range(60)),
]


def _ftfy_char_fixers():
    from ftfy import fixes

    return [fixes.fix_c1_controls, fixes.fix_latin_ligatures, fixes.fix_character_width,
            fixes.uncurl_quotes]


def char_map() -> dict[str, str]:
    """Per-character replacements that ftfy.fix_text applies independently of context."""
    fixers = _ftfy_char_fixers()
    out = {}
    for cp in range(0x110000):
        if 0xD800 <= cp <= 0xDFFF:
            continue
        s = chr(cp)
        t = s
        while True:
            prev = t
            for f in fixers:
                t = f(t)
            if t == prev:
                break
        if t != s:
            out[s] = t
    return out


def _char_class(chars) -> str:
    """An Oniguruma character class matching exactly ``chars`` (ranges compressed)."""
    cps = sorted(ord(c) for c in chars)
    parts = []
    i = 0
    while i < len(cps):
        j = i
        while j + 1 < len(cps) and cps[j + 1] == cps[j] + 1:
            j += 1
        if j == i:
            parts.append("\\x{%x}" % cps[i])
        else:
            parts.append("\\x{%x}-\\x{%x}" % (cps[i], cps[j]))
        i = j + 1
    return "[" + "".join(parts) + "]"


def build_normalizer():
    from ftfy.chardata import CONTROL_CHARS

    groups: dict[str, list[str]] = defaultdict(list)
    for src, dst in char_map().items():
        groups[dst].append(src)
    seq = []
    # One Replace per distinct target; sorted for a deterministic file.
    for dst in sorted(groups):
        seq.append(normalizers.Replace(Regex(_char_class(groups[dst])), dst))
    seq.append(normalizers.Replace(Regex(ANSI_ESCAPE), ""))
    seq.append(normalizers.Replace(Regex(_char_class(chr(c) for c in CONTROL_CHARS)), ""))
    seq.append(normalizers.NFC())
    seq.append(normalizers.Replace(Regex(_char_class(PY_WHITESPACE) + "+"), " "))
    seq.append(normalizers.Strip(left=True, right=True))
    seq.append(normalizers.Lowercase())
    return normalizers.Sequence(seq)


def build_tokenizer(bpe_path: str | None = None) -> Tokenizer:
    """The tokenizer described in the module docstring."""
    bpe_path = bpe_path or default_bpe()
    # Same slicing and vocabulary order as open_clip.tokenizer.SimpleTokenizer.__init__.
    merges = gzip.open(bpe_path).read().decode("utf-8").split("\n")
    merges = merges[1:49152 - 256 - 2 + 1]
    merges = [tuple(m.split()) for m in merges]
    vocab = list(bytes_to_unicode().values())
    vocab = vocab + [v + "</w>" for v in vocab]
    vocab += ["".join(m) for m in merges]
    vocab += [SOT, EOT]
    assert len(vocab) == 49408, len(vocab)
    vocab_map = {t: i for i, t in enumerate(vocab)}
    assert len(vocab_map) == len(vocab)

    bpe = models.BPE(vocab=vocab_map, merges=merges, end_of_word_suffix="</w>",
                     fuse_unk=False, byte_fallback=False)
    tok = Tokenizer(bpe)
    tok.normalizer = build_normalizer()
    tok.pre_tokenizer = pre_tokenizers.Sequence([
        pre_tokenizers.Split(Regex(CLIP_SPLIT), behavior="removed", invert=True),
        pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=False),
    ])
    tok.decoder = decoders.Sequence([
        decoders.ByteLevel(),
        decoders.Replace("</w>", " "),
        decoders.Strip(" ", 0, 1),
    ])
    tok.add_special_tokens([
        AddedToken(SOT, special=True, normalized=False),
        AddedToken(EOT, special=True, normalized=False),
    ])
    assert tok.token_to_id(SOT) == SOT_ID and tok.token_to_id(EOT) == EOT_ID
    assert tok.get_vocab_size(with_added_tokens=True) == 49408
    return tok


def assemble(body: list[int], context_length: int = CONTEXT_LENGTH) -> list[int]:
    """open_clip 4.3 tokenize(): [sot] + body + [eot], cut to context_length with the last id
    forced to eot (so sot + the first 75 body ids + eot), then padded with 0."""
    ids = [SOT_ID] + list(body) + [EOT_ID]
    if len(ids) > context_length:
        ids = ids[:context_length]
        ids[-1] = EOT_ID
    return ids + [0] * (context_length - len(ids))


def reference_ids(text: str) -> list[int]:
    return open_clip.tokenize([text])[0].tolist()


def ours_ids(tok: Tokenizer, text: str) -> list[int]:
    return assemble(tok.encode(text, add_special_tokens=False).ids)


def sweep(tok: Tokenizer) -> list[int]:
    """Compare every code point (in 'x{c}y' and alone) with SimpleTokenizer.encode. Returns the
    code points that differ."""
    ref = SimpleTokenizer()
    bad = []
    cps = [c for c in range(0x110000) if not 0xD800 <= c <= 0xDFFF]
    chunk = 4096
    for start in range(0, len(cps), chunk):
        part = cps[start:start + chunk]
        texts = []
        for c in part:
            texts.append(f"x{chr(c)}y")
            texts.append(f"{chr(c)}{chr(c)}A")
        enc = tok.encode_batch(texts, add_special_tokens=False)
        for k, c in enumerate(part):
            for j in (2 * k, 2 * k + 1):
                if enc[j].ids != ref.encode(texts[j]):
                    bad.append(c)
                    break
    return bad


def fuzz(tok: Tokenizer, n: int, seed: int = 0) -> list[str]:
    """Random strings over a pool of tricky characters; returns those whose ids differ."""
    import random

    rng = random.Random(seed)
    pool = (list("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789")
            + list(" \t\n\r\x0b\x0c\xa0\u2003\u3000\u2028\x1c\x85")
            + list("!\"#$%'()*+,-./:;<=>?@[\\]^_`{|}~")
            + list("éèêëàâäîïôöùûüçñßÉÈÀÅØæœłšžİıſﬁﬂĳ")
            + list("\u2018\u2019\u201c\u201d\u2026\u2014\u00ad\u200b\u200d\ufeff\u0301\u0308")
            + list("ＡＢｃｄ１２！？，。ｶﾞﾟ")
            + list("椅子桌床電視日本語한국어ไทยعربيעברית")
            + ["🪑", "👍", "🏽", "👨", "🇩", "🇪", "\U0001F600"])
    bad = []
    texts = ["".join(rng.choice(pool) for _ in range(rng.randint(0, 40))) for _ in range(n)]
    for text, enc in zip(texts, tok.encode_batch(texts, add_special_tokens=False)):
        if assemble(enc.ids) != reference_ids(text):
            bad.append(text)
    return bad


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("tests/fixtures/clip-tiny/tokenizer.json"))
    ap.add_argument("--tokens-fixture", type=Path,
                    default=Path("tests/fixtures/clip-parity/tokens.json"))
    ap.add_argument("--sweep", action="store_true",
                    help="also compare all Unicode code points with SimpleTokenizer (~7 min)")
    ap.add_argument("--fuzz", type=int, default=0, metavar="N",
                    help="also compare N seeded random strings of tricky characters")
    args = ap.parse_args()

    tok = build_tokenizer()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tok.save(str(args.out), pretty=False)
    # Reload from disk, as the Rust side will.
    tok = Tokenizer.from_file(str(args.out))

    entries = []
    mismatches = 0
    for text in PHRASES:
        ref = reference_ids(text)
        ours = ours_ids(tok, text)
        if ref != ours:
            mismatches += 1
            print(f"MISMATCH {text!r}\n  ref  {ref}\n  ours {ours}", file=sys.stderr)
        body = tok.encode(text, add_special_tokens=False).ids
        entries.append({"text": text, "n_body_tokens": len(body), "truncated": len(body) > 75,
                        "ids": ref})
    args.tokens_fixture.parent.mkdir(parents=True, exist_ok=True)
    doc = {
        "about": ("Reference CLIP token ids from open_clip.tokenize (open_clip_torch "
                  f"{open_clip.__version__}), context length 77. Assembly: [49406] + body + "
                  "[49407]; if longer than 77 it is cut to 77 and the last id set to 49407 "
                  "(sot + first 75 body ids + eot); then padded with 0. 'n_body_tokens' is "
                  "the number of BPE ids before assembly. Made by scripts/clip/make_tokenizer.py."),
        "context_length": CONTEXT_LENGTH,
        "sot_id": SOT_ID,
        "eot_id": EOT_ID,
        "pad_id": 0,
        "phrases": entries,
    }
    with open(args.tokens_fixture, "w", encoding="utf-8") as f:
        json.dump(doc, f, ensure_ascii=False, indent=1)
        f.write("\n")
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes), {args.tokens_fixture}: "
          f"{len(entries)} phrases, {mismatches} mismatches")

    if args.fuzz:
        bad = fuzz(tok, args.fuzz)
        print(f"fuzz: {len(bad)} of {args.fuzz} random strings differ")
        for text in bad[:20]:
            print(f"  {text!r}")
    if args.sweep:
        bad = sweep(tok)
        print(f"sweep: {len(bad)} code points differ"
              + (": " + " ".join("U+%04X" % c for c in bad[:200]) if bad else ""))
    return 1 if mismatches else 0


if __name__ == "__main__":
    sys.exit(main())
