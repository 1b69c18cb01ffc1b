"""`lvd bench probe`: how fast this machine does the pipeline's kind of work, to read wall-clock figures by.

The machines these benchmarks run on change from day to day: another CPU, neighbours of their own.
A `dvc repro` of 34 minutes on one day and of 28 on another says little until the two machines
are compared on the same work. The probe is that work, fixed, in this process on one thread, and
written against the libraries alone (torch, numpy, scipy, pillow), not against this package, so
that a change to our code does not change it:

- training: 100 steps of Adam on an EdgeConv-shaped network (the default score network's widths:
  messages of 2 x 128 features through three 128-wide layers, 32 scenes of 8 objects, 64 edges
  each), forward and backward, the kind of work of stages train and joint (about half of a
  `dvc repro`);
- images: 120 photo-sized images (400 pixels per metre on a 0.9 x 0.6 m table) drawn with pillow,
  blurred, then segmented with scipy.ndimage (labels, a distance transform, each blob's box), the
  kind of work of imagine, detect and DALL-E-Bot-style's baselines (about a third).

Printed: the CPU, the median seconds of each part over `--repeats` runs after a warm-up, and their
sum. Two probes give the ratio of two machines' speeds at this work; `lvd bench repro` runs it
before and after its `dvc repro`, so that its minutes come with the machine's speed that day.

    lvd bench probe               # about 20 s
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from lvdiffusor.bench.timer import median_seconds

TRAIN_STEPS = 100
HIDDEN = 128
SCENES, OBJECTS = 32, 8
IMAGES = 120
IMAGE_SIZE = (360, 240)  # dinner_vanilla's photo at 400 pixels per metre


@dataclass(frozen=True)
class Probe:
    """The median seconds of each part of the probe, and where it ran."""

    cpu: str
    train_s: float
    images_s: float
    repeats: int

    @property
    def total_s(self) -> float:
        return self.train_s + self.images_s

    def line(self) -> str:
        return (f"probe ({self.cpu}, one thread, median of {self.repeats}): {self.total_s:.2f} s = training "
                f"{self.train_s:.2f} s + images {self.images_s:.2f} s (lvd bench probe)")


def cpu_model() -> str:
    """Returns the CPU's model name as /proc/cpuinfo gives it (platform.processor() elsewhere)."""
    import platform

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return " ".join(line.split(":", 1)[1].split())
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def _median_seconds(work: Callable[[], object], repeats: int) -> float:
    """Returns timer.median_seconds of `work` after one warm-up call (the allocator, the libraries' first calls)."""
    work()
    return median_seconds(work, repeats)


def _training() -> Callable[[], float]:
    """Returns the training part: a fresh, seeded network and TRAIN_STEPS steps of it per call."""
    import torch

    def run() -> float:
        gen = torch.Generator().manual_seed(0)
        x = torch.randn(SCENES, OBJECTS, 4, generator=gen)
        target = torch.randn(SCENES, OBJECTS, 4, generator=gen)
        torch.manual_seed(0)
        encode = torch.nn.Linear(4, HIDDEN)
        edge = torch.nn.Sequential(torch.nn.Linear(2 * HIDDEN, HIDDEN), torch.nn.ReLU(),
                                   torch.nn.Linear(HIDDEN, HIDDEN), torch.nn.ReLU(), torch.nn.Linear(HIDDEN, HIDDEN))
        head = torch.nn.Linear(HIDDEN, 4)
        parameters = [*encode.parameters(), *edge.parameters(), *head.parameters()]
        opt = torch.optim.Adam(parameters, lr=1e-3)
        loss = torch.zeros(())
        for _ in range(TRAIN_STEPS):
            h = encode(x)  # (B, N, H)
            pairs = torch.cat([h[:, :, None].expand(-1, -1, OBJECTS, -1), h[:, None].expand(-1, OBJECTS, -1, -1)], -1)
            out = head(edge(pairs).mean(dim=2))
            loss = ((out - target) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        return float(loss.detach())

    return run


def _images() -> Callable[[], int]:
    """Returns the images part: IMAGES seeded table photos drawn, blurred and segmented per call."""
    import numpy as np
    from PIL import Image, ImageDraw, ImageFilter
    from scipy import ndimage

    def run() -> int:
        rng = np.random.default_rng(0)
        found = 0
        for _ in range(IMAGES):
            image = Image.new("RGB", IMAGE_SIZE, (150, 110, 70))
            draw = ImageDraw.Draw(image)
            for _ in range(7):
                u, v = rng.uniform(20, IMAGE_SIZE[0] - 20), rng.uniform(20, IMAGE_SIZE[1] - 20)
                w, h = rng.uniform(6, 50, size=2)
                colour = tuple(int(c) for c in rng.integers(170, 255, size=3))
                box = (u - w, v - h, u + w, v + h)
                (draw.ellipse if rng.random() < 0.5 else draw.rectangle)(box, fill=colour)
            pixels = np.asarray(image.filter(ImageFilter.GaussianBlur(1.2)), dtype=np.float32) / 255.0
            noisy = pixels + rng.normal(0.0, 0.01, pixels.shape).astype(np.float32)
            mask = noisy.mean(axis=-1) > 0.6
            labels, n = ndimage.label(mask)
            depth = ndimage.distance_transform_edt(mask)
            for k, box in enumerate(ndimage.find_objects(labels), start=1):
                if box is not None and (depth[box] * (labels[box] == k)).max() > 2.0:
                    found += 1
        return found

    return run


def probe(repeats: int = 3) -> Probe:
    """Returns the probe's median seconds on this machine, with one torch thread."""
    import torch

    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        train_s = _median_seconds(_training(), repeats)
        images_s = _median_seconds(_images(), repeats)
    finally:
        torch.set_num_threads(threads)
    return Probe(cpu_model(), train_s, images_s, repeats)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lvd bench probe", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each part (the median is printed)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    print(probe(repeats=args.repeats).line(), flush=True)
    return 0
