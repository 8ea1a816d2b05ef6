#!/usr/bin/env python3
"""One decode pass over a video's frames with PyAV (what lerobot decodes with), to RGB24: the
cost that scoring a video dataset may add over the same frames stored as pixels.

    video_decode_pass.py FILE.mp4 [...]   prints {"frames": N, "seconds": S} for all files
"""
import json
import sys
import time

import av

frames, t0 = 0, time.perf_counter()
for path in sys.argv[1:]:
    with av.open(path) as container:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        for frame in container.decode(stream):
            frame.to_ndarray(format="rgb24")
            frames += 1
print(json.dumps({"frames": frames, "seconds": round(time.perf_counter() - t0, 3)}))
