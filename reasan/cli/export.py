"""reasan-export RUN --out DIR: ONNX + weights + metadata of a trained policy, checked against torch."""

from __future__ import annotations

import argparse
from pathlib import Path

from reasan.cli import user_errors
from reasan.cli.outputs import add_version


@user_errors
def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="reasan-export", description=__doc__)
    p.add_argument("run", type=Path, help="run folder (latest checkpoint) or a model_<it>.pt file")
    p.add_argument("--out", type=Path, required=True, help="output folder, e.g. exported/loco")
    p.add_argument("--force", action="store_true", help="replace a folder that holds a model of another task")
    add_version(p)
    args = p.parse_args(argv)
    from reasan.policies.export import export_run

    summary = export_run(args.run, args.out, force=args.force)
    print(f"exported {summary['checkpoint']} (iteration {summary['iteration']}) to {args.out}/policy.onnx; "
          f"ONNX vs torch max abs error {summary['parity_max_abs_error']:.2e}")
    if summary["replaced"]:
        print(f"replaced in {args.out}: {', '.join(summary['replaced'])}")
    if summary["dropped"]:
        print(f"removed from {args.out} (they described the replaced model): {', '.join(summary['dropped'])}")


if __name__ == "__main__":
    main()
