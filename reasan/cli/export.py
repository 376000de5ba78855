"""reasan-export RUN --out DIR: ONNX + weights + metadata of a trained policy, checked against torch."""

from __future__ import annotations

import argparse
from pathlib import Path

from reasan.cli import user_errors


@user_errors
def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="reasan-export", description=__doc__)
    p.add_argument("run", type=Path, help="run folder (latest checkpoint) or a model_<it>.pt file")
    p.add_argument("--out", type=Path, required=True, help="output folder, e.g. models/loco")
    args = p.parse_args(argv)
    from reasan.deploy.export import export_run

    summary = export_run(args.run, args.out)
    print(f"exported {summary['checkpoint']} (iteration {summary['iteration']}) to {args.out}/policy.onnx; "
          f"ONNX vs torch max abs error {summary['parity_max_abs_error']:.2e}")


if __name__ == "__main__":
    main()
