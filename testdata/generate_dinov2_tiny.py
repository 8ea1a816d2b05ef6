"""Writes testdata/dinov2_tiny/: a DINOv2 with small random weights in Hugging Face layout
(config.json + model.safetensors, as `save_pretrained` writes them) and the outputs the
transformers implementation gives for seeded inputs, so that scizor-convert's candle DINOv2 can
be checked against it without a download.

Needs torch and transformers (the heavy venv of scripts/check-lerobot.sh has torch; add
`pip install transformers==4.57.3`):

    target/venv-lerobot/bin/python testdata/generate_dinov2_tiny.py --out testdata/dinov2_tiny
"""
import argparse
import json
import pathlib

import numpy as np
import torch
import transformers
from safetensors.torch import save_file
from transformers import Dinov2Config, Dinov2Model


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    # DINOv2's layout at a tiny size: 14-pixel patches, a 4 x 4 grid of trained positions (so
    # the 84 px and 42 px inputs below take the bicubic interpolation path), layer scale.
    config = Dinov2Config(hidden_size=32, num_hidden_layers=2, num_attention_heads=4, mlp_ratio=4,
                          image_size=56, patch_size=14, layerscale_value=1.0)
    model = Dinov2Model(config).eval()
    # Every parameter random, layer norms and layer scales included, so each one is tested.
    with torch.no_grad():
        for name, p in model.named_parameters():
            p.copy_(torch.randn_like(p) * (0.3 if p.dim() > 1 else 0.5) + (1.0 if name.endswith(("norm1.weight", "norm2.weight", "layernorm.weight")) else 0.0))
    args.out.mkdir(parents=True, exist_ok=True)
    model.save_pretrained(args.out, safe_serialization=True)
    rng = np.random.default_rng(args.seed)
    tensors, cases = {}, {}
    for name, (batch, size) in {"interpolated_84": (2, 84), "trained_grid_56": (1, 56), "downsampled_42": (1, 42)}.items():
        pixels = rng.standard_normal((batch, 3, size, size)).astype(np.float32)
        with torch.no_grad():
            out = model(pixel_values=torch.from_numpy(pixels)).last_hidden_state.numpy()
        tensors[f"{name}.pixel_values"] = torch.from_numpy(pixels)
        tensors[f"{name}.last_hidden_state"] = torch.from_numpy(out)
        cases[name] = {"pixel_values": list(pixels.shape), "last_hidden_state": list(out.shape)}
    save_file(tensors, args.out / "expected.safetensors")
    meta = {"transformers": transformers.__version__, "torch": torch.__version__, "seed": args.seed, "cases": cases}
    (args.out / "expected.json").write_text(json.dumps(meta, indent=1) + "\n")


if __name__ == "__main__":
    main()
