"""Repack the warp-lang wheel small enough for two device uploads (run here, not on the device).

Drops warp/tests/, warp/examples/ and warp-clang (warp's CPU-device compiler: jobs there run warp on CUDA only),
recompresses every member with LZMA (pip installs such wheels),
rewrites RECORD, and splits the result into .whlA/warp.part0 and .whlB/warp.part1 with its sha256 in
.whlA/warp.sha256. scripts/gpu/warp_join.sh puts the halves back together on the device.
"""

from __future__ import annotations

import hashlib
import sys
import zipfile
from pathlib import Path

DROP = ("warp/tests/", "warp/examples/", "warp/bin/warp-clang.so")


def repack(src: Path, dst: Path) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", compression=zipfile.ZIP_LZMA) as zout:
        record_name = next(n for n in zin.namelist() if n.endswith(".dist-info/RECORD"))
        kept = [i for i in zin.infolist() if not i.filename.startswith(DROP) and i.filename != record_name]
        for info in kept:
            zout.writestr(info, zin.read(info.filename), compress_type=zipfile.ZIP_LZMA)
        record = [line for line in zin.read(record_name).decode().splitlines() if not line.startswith(DROP)]
        zout.writestr(record_name, "\n".join(record) + "\n", compress_type=zipfile.ZIP_LZMA)


def main() -> None:
    src = Path(sys.argv[1])
    root = Path(sys.argv[2]) if len(sys.argv) > 2 else Path(".")
    packed = root / ".whlA" / src.name
    packed.parent.mkdir(exist_ok=True)
    (root / ".whlB").mkdir(exist_ok=True)
    repack(src, packed)
    data = packed.read_bytes()
    half = len(data) // 2
    (root / ".whlA" / "warp.part0").write_bytes(data[:half])
    (root / ".whlB" / "warp.part1").write_bytes(data[half:])
    (root / ".whlA" / "warp.sha256").write_text(f"{hashlib.sha256(data).hexdigest()}  {src.name}\n")
    packed.unlink()
    print(f"{src.name}: {len(data) / 2**20:.1f} MiB in two parts of {half / 2**20:.1f} MiB")


if __name__ == "__main__":
    main()
