"""transformers' Dinov2Model in PyTorch on the CPU, the encoder the SCIZOR reference runs, on the
same model folders and frame size as examples/encoder_throughput.rs: one JSON line per model with
frames per second of the forward pass (batches of 16 uint8 frames normalised as the HF image
processor does, after one warm-up batch), pooled as ours is (CLS + 4 x 4 average pool)."""
import argparse
import json
import pathlib
import time

import numpy as np
import torch
from transformers import Dinov2Model

MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32).reshape(1, 3, 1, 1)
STD = np.array([0.229, 0.224, 0.225], dtype=np.float32).reshape(1, 3, 1, 1)


def encode(model, frames):
    out = []
    for i in range(0, len(frames), 16):
        x = frames[i:i + 16].transpose(0, 3, 1, 2).astype(np.float32) / 255.0
        x = torch.from_numpy((x - MEAN) / STD)
        with torch.no_grad():
            h = model(pixel_values=x).last_hidden_state
        n = h.shape[1] - 1
        g = int(round(n ** 0.5))
        grid = h[:, 1:].transpose(1, 2).reshape(h.shape[0], h.shape[2], g, g)
        pooled = torch.nn.functional.adaptive_avg_pool2d(grid, 4).flatten(2).transpose(1, 2)
        out.append(torch.cat([h[:, :1], pooled], 1))
    return torch.cat(out)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--models", type=pathlib.Path, default=pathlib.Path("bench/out/encoders"))
    p.add_argument("--frames", type=int, default=64)
    p.add_argument("--size", type=int, default=224)
    p.add_argument("--variants", default="small,base,large")
    args = p.parse_args()
    rng = np.random.default_rng(2)
    frames = rng.integers(0, 256, size=(args.frames, args.size, args.size, 3), dtype=np.uint8)
    for name in args.variants.split(","):
        model = Dinov2Model.from_pretrained(args.models / f"dinov2-{name}-random").eval()
        encode(model, frames[:16])
        start = time.perf_counter()
        encode(model, frames)
        seconds = time.perf_counter() - start
        print(json.dumps({"tool": f"transformers {__import__('transformers').__version__} / torch {torch.__version__}",
                          "encoder": f"dinov2-{name}", "stage": "encoder (forward + pooling)", "size": args.size,
                          "frames": args.frames, "seconds": seconds, "frames_per_s": args.frames / seconds,
                          "threads": torch.get_num_threads()}))


if __name__ == "__main__":
    main()
