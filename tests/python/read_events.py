"""Reads a roam run directory's TensorBoard event files with TensorBoard's own
readers and prints their scalars as JSON, for tests/src/tensorboard.rs:

- "raw": every scalar of every event, in file order, as TensorBoard's
  EventFileLoader yields them: {tag: [[step, value, wall_time], ...]};
- "shown": what TensorBoard itself would show, from its EventAccumulator
  (which purges points it sees written twice): {tag: [[step, value], ...]}.

Usage: read_events.py RUN_DIR
"""

import glob
import json
import os
import sys

from tensorboard.backend.event_processing import event_accumulator, event_file_loader


def scalar_value(value):
    """The float of a summary value: simple_value, or a scalar tensor (newer writers)."""
    if value.HasField("simple_value"):
        return value.simple_value
    if value.HasField("tensor") and value.tensor.float_val:
        return value.tensor.float_val[0]
    return None


def raw_scalars(run_dir):
    files = sorted(glob.glob(os.path.join(run_dir, "*tfevents*")))
    if not files:
        sys.exit(f"no event file in {run_dir}")
    scalars = {}
    for path in files:
        for event in event_file_loader.EventFileLoader(path).Load():
            if event.HasField("file_version"):
                if event.file_version != "brain.Event:2":
                    sys.exit(f"{path}: file_version {event.file_version!r}")
                continue
            for value in event.summary.value:
                v = scalar_value(value)
                if v is not None:
                    scalars.setdefault(value.tag, []).append([event.step, v, event.wall_time])
    return scalars


def shown_scalars(run_dir):
    acc = event_accumulator.EventAccumulator(run_dir, size_guidance={event_accumulator.SCALARS: 0})
    acc.Reload()
    return {tag: [[s.step, s.value] for s in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def main():
    run_dir = sys.argv[1]
    json.dump({"raw": raw_scalars(run_dir), "shown": shown_scalars(run_dir)}, sys.stdout)


if __name__ == "__main__":
    main()
