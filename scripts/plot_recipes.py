"""Picture of SoftChase success against CPU minutes for shield training recipes (docs/results.md).

usage: python scripts/plot_recipes.py OUT.png LABEL=points.json [LABEL=points.json ...]
Each JSON is a list of {"minutes": ..., "softchase": ...} rows (one per evaluated checkpoint)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from reasan.eval.curves import line_chart, write_chart


def main() -> None:
    out, specs = Path(sys.argv[1]), sys.argv[2:]
    series = {}
    for spec in specs:
        label, path = spec.split("=", 1)
        series[label] = [(row["minutes"], row["softchase"]) for row in json.loads(Path(path).read_text())]
    image = line_chart(series, "training minutes on the 2-core CPU", "SoftChase L9 success %",
                       "Shield recipes: SoftChase level 9 success (CPU MuJoCo, 50 episodes, seed 1)", bar=85.0)
    print(write_chart(out, image))


if __name__ == "__main__":
    main()
