#!/usr/bin/env python3
"""Bundles into a repaired wheel the shared libraries that the manylinux policy lets it take
from the system but that a minimal machine lacks (Debian's FFmpeg links libX11, libxcb, GLib
and their kin through libva, libvdpau and libavdevice). A fresh Debian 12 without them could not
start the binary: `error while loading shared libraries: libX11.so.6`. The binary's RPATH
(`$ORIGIN/../scizor_convert.libs`, a DT_RPATH, which also serves its libraries' lookups) finds
them there. Only glibc itself and the compiler's runtime stay the system's.

    graft_system_libs.py WHEEL     rewrites WHEEL in place (RECORD updated)
"""

from __future__ import annotations

import base64
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile

# glibc's own libraries, the loader and the compiler runtime: every Linux with Python has them,
# and a private copy of glibc would break the process.
SYSTEM = ("linux-vdso", "ld-linux", "libc.so", "libm.so", "libdl.so", "librt.so", "libpthread.so",
          "libresolv.so", "libutil.so", "libnsl.so", "libgcc_s.so", "libstdc++.so", "libmvec.so")


def record_line(root: str, relative: str) -> str:
    data = open(os.path.join(root, relative), "rb").read()
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{relative},sha256={digest},{len(data)}"


def main(wheel: str) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        with zipfile.ZipFile(wheel) as z:
            z.extractall(tmp)
            for info in z.infolist():  # keep the executable bits
                mode = info.external_attr >> 16
                if mode:
                    os.chmod(os.path.join(tmp, info.filename), mode)
        libs = next(os.path.join(tmp, d) for d in os.listdir(tmp) if d.endswith(".libs"))
        binaries = [os.path.join(tmp, d, f) for d in os.listdir(tmp) if d.endswith(".scripts")
                    for f in os.listdir(os.path.join(tmp, d))]
        grafted = []
        for binary in binaries:
            out = subprocess.run(["ldd", binary], capture_output=True, text=True, check=True).stdout
            for line in out.splitlines():
                name, _, rest = line.strip().partition(" => ")
                path = rest.split(" (")[0].strip()
                if "not found" in rest:
                    print(f"error: {binary}: {name} not found", file=sys.stderr)
                    return 1
                if not path.startswith("/") or path.startswith(tmp) or name.startswith(SYSTEM):
                    continue
                target = os.path.join(libs, name)
                if not os.path.exists(target):
                    shutil.copy2(os.path.realpath(path), target)
                    grafted.append(name)
        dist_info = next(d for d in os.listdir(tmp) if d.endswith(".dist-info"))
        record = os.path.join(dist_info, "RECORD")
        files = sorted(os.path.relpath(os.path.join(d, f), tmp) for d, _, fs in os.walk(tmp) for f in fs)
        lines = [record_line(tmp, f) for f in files if f != record] + [f"{record},,"]
        open(os.path.join(tmp, record), "w").write("\n".join(lines) + "\n")
        rebuilt = wheel + ".tmp"
        with zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED) as z:
            # dist-info last, as wheels write it.
            for f in sorted(files, key=lambda f: (f.startswith(dist_info), f)):
                z.write(os.path.join(tmp, f), f)
        os.replace(rebuilt, wheel)
        print(f"grafted {len(grafted)} system libraries: {' '.join(sorted(grafted))}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
