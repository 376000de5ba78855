"""reasan-export RUN --out DIR: ONNX (float and int8) + weights + metadata of a trained policy, checked against
torch; reasan-export --quantize DIR adds the int8 graph to an older export."""

from __future__ import annotations

import argparse
from pathlib import Path

from reasan.artifacts import POLICY_INT8_FILE
from reasan.cli import user_errors
from reasan.cli.outputs import add_version
from reasan.errors import ReasanError


@user_errors
def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="reasan-export", description=__doc__)
    p.add_argument("run", type=Path, nargs="?", help="run folder (latest checkpoint) or a model_<it>.pt file")
    p.add_argument("--out", type=Path, help="output folder, e.g. exported/loco")
    p.add_argument("--force", action="store_true", help="replace an export of another task (files no export wrote "
                   "are never removed: a folder holding any is refused)")
    p.add_argument("--average", type=int, default=1, metavar="N", help="export the mean of the actor weights of "
                   "the run folder's last N checkpoints (default 1: the latest checkpoint alone)")
    p.add_argument("--quantize", type=Path, metavar="EXPORTED_DIR", help="instead of exporting a run: add the int8 "
                   "graph policy_int8.onnx to a folder exported before int8 graphs, from its policy.onnx")
    add_version(p)
    args = p.parse_args(argv)
    if args.quantize is not None:
        if args.run is not None or args.out is not None:
            raise ReasanError("--quantize EXPORTED_DIR works on an exported folder alone; drop RUN and --out")
        from reasan.policies.quantize import add_int8

        existed = (args.quantize / POLICY_INT8_FILE).is_file()
        error = add_int8(args.quantize)
        print(f"{'replaced' if existed else 'wrote'} {args.quantize / POLICY_INT8_FILE}; int8 vs float actions within "
              f"{100 * error:.2f} % of their range over a random rollout")
        return
    if args.average < 1:
        raise ReasanError(f"--average {args.average}: give the number of checkpoints to average, 1 or more")
    if args.run is None or args.out is None:
        raise ReasanError("give a run folder or checkpoint and --out DIR (or --quantize EXPORTED_DIR)")
    from reasan.policies.export import export_run

    made = not args.out.parent.exists()
    try:
        summary = export_run(args.run, args.out, force=args.force, average=args.average)
    except KeyboardInterrupt:
        raise KeyboardInterrupt(f"{args.out} left as it was") from None
    if made:
        print(f"made folder {args.out.parent}")
    if summary.get("averaged_checkpoints"):
        print(f"averaged the actor weights of {', '.join(summary['averaged_checkpoints'])}")
    print(f"exported {summary['checkpoint']} (iteration {summary['iteration']}) to {args.out}/policy.onnx and "
          f"policy_int8.onnx; ONNX vs torch max abs error {summary['parity_max_abs_error']:.2e}, int8 vs float "
          f"{100 * summary['int8_relative_error']:.2f} % of the action range")
    if summary["replaced"]:
        print(f"replaced in {args.out}: {', '.join(summary['replaced'])}")
    if summary["dropped"]:
        print(f"removed from {args.out} (the earlier export's files this one does not write): "
              f"{', '.join(summary['dropped'])}")


if __name__ == "__main__":
    main()
