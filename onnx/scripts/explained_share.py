"""How many training segments slow (the "slowing" cruise rule) and how many
of those slowings have a visible cause (the "explained" rule).

    onnx/.venv-train/bin/python onnx/scripts/explained_share.py --data onnx/datasets/v1-8s [--draws 3000]
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_train.conditions import clean_future_track, cruise_applies, slowing_explained  # noqa: E402
from citra_train.data import SegmentPool  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True)
    p.add_argument("--draws", type=int, default=3000)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    pool = SegmentPool("train", root=a.data)
    rng = np.random.default_rng(a.seed)
    slowing = explained = 0
    for j in rng.integers(0, len(pool.index), a.draws):
        seg = pool.get(int(j))
        if cruise_applies(clean_future_track(seg), seg.states.shape[1], "slowing"):
            slowing += 1
            explained += slowing_explained(seg)
    print(f"draws {a.draws}: slowing {slowing} ({slowing / a.draws:.3f}), "
          f"explained {explained} ({explained / max(slowing, 1):.3f} of slowing)")


if __name__ == "__main__":
    main()
