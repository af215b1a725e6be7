"""What decoding a video costs `run` (issue 17): FFmpeg's thread types, and whether
skipping the non-reference frames (``skip_frame = "NONREF"``) would yield the frames the
reader must yield.

    python -m bench.bench_decode [--clip PATH] [--every 2] [--repeats 2]

Each setting decodes the whole clip with PyAV and converts every ``every``-th frame to
RGB, as ``VideoRecording.frames(every=...)`` does (CPU-s of this process, all threads).
NONREF only yields the same frames when every frame the reader keeps is a reference
frame: H.264's ``nal_ref_idc`` of each packet's slices (read from the packets, nothing
decoded) says which are, in display order.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

import av

from bench.bench_console import CLIP
from bench.common import machine

_SLICE_TYPES = range(1, 6)  # coded slice NAL unit types (5: IDR)


def decode(clip: Path, every: int, threads: str, nonref: bool = False) -> dict[str, Any]:
    cpu0, wall0 = sum(os.times()[:2]), time.perf_counter()
    decoded = 0
    with av.open(str(clip)) as container:
        stream = container.streams.video[0]
        if threads == "NONE":
            stream.codec_context.thread_count = 1
        else:
            stream.thread_type = threads
        if nonref:
            stream.codec_context.skip_frame = "NONREF"
        for frame in container.decode(stream):
            if decoded % every == 0:  # with NONREF this is not the reader's frame: cost only
                frame.to_ndarray(format="rgb24")
            decoded += 1
    return {
        "cpu_s": sum(os.times()[:2]) - cpu0,
        "wall_s": time.perf_counter() - wall0,
        "decoded": decoded,
    }


def reference_frames(clip: Path) -> tuple[int, set[int]]:
    """The clip's frame count and the display indices of its reference frames (H.264 in
    MP4: length-prefixed NAL units)."""
    slices: list[tuple[int, bool]] = []  # (pts, any slice is a reference)
    with av.open(str(clip)) as container:
        stream = container.streams.video[0]
        if stream.codec_context.name != "h264":
            raise SystemExit(f"{clip}: {stream.codec_context.name}, not h264: not checked")
        for packet in container.demux(stream):
            if not packet.size or packet.pts is None:
                continue
            data, i, ref = bytes(packet), 0, False
            while i + 5 <= len(data):
                size, header = int.from_bytes(data[i : i + 4], "big"), data[i + 4]
                if header & 0x1F in _SLICE_TYPES and header >> 5 & 0x3:
                    ref = True
                i += 4 + size
            slices.append((packet.pts, ref))
    order = {pts: k for k, pts in enumerate(sorted(pts for pts, _ in slices))}
    return len(order), {order[pts] for pts, ref in slices if ref}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clip", type=Path, default=CLIP)
    ap.add_argument("--every", type=int, default=2, help="the reader keeps every N-th frame")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    print(f"machine: {machine()}; load {'/'.join(f'{x:.1f}' for x in os.getloadavg())}")
    frames, refs = reference_frames(args.clip)
    kept = set(range(0, frames, args.every))
    missing = sorted(kept - refs)
    print(
        f"{args.clip.name}: {frames} frames, {len(refs)} reference frames "
        f"(first {sorted(refs)[:8]}); the reader keeps {len(kept)} (every {args.every}-th "
        f"from 0), {len(missing)} of them non-reference: NONREF "
        + ("would yield the same frames" if not missing else "would drop them")
    )
    settings = [("AUTO", False), ("SLICE", False), ("FRAME", False), ("NONE", False)]
    settings += [("AUTO", True)]
    for r in range(args.repeats):
        for threads, nonref in settings:
            d = decode(args.clip, args.every, threads, nonref)
            print(
                f"  repeat {r}: threads {threads:5}{' NONREF' if nonref else '       '} "
                f"{d['cpu_s']:.2f} CPU-s, {d['wall_s']:.2f} s wall, {d['decoded']} frames decoded",
                flush=True,
            )


if __name__ == "__main__":
    main()
