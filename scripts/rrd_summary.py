#!/usr/bin/env python3
"""Summarises a rerun recording (.rrd) as JSON, for tests/recording.rs and for people.

    python3 scripts/rrd_summary.py OUT/run.rrd

prints {"rerun_sdk": VERSION, "entities": {PATH: {ARCHETYPE: {"rows": N, "static": BOOL,
"times": {TIMELINE: [values...]}}}}}: for every entity path, every archetype logged there
(from the component column names, `Transform3D:translation` -> `Transform3D`), how many rows
carry it, and at which times of each user timeline (`log_time`/`log_tick` are left out).
Reads with the rerun-sdk Python package (`rerun.experimental.RrdReader`), pinned to the
version ras writes with (scripts/setup installs it).
"""

import json
import sys
from collections import defaultdict

SKIP_TIMELINES = {"log_time", "log_tick"}


def summarise(path):
    import rerun as rr
    from rerun.experimental import RrdReader

    entities = defaultdict(dict)
    for chunk in RrdReader(path).stream():
        entity = chunk.entity_path
        if entity.startswith("/__"):
            continue  # recording properties
        batch = chunk.to_record_batch()
        names = batch.schema.names
        timelines = [t for t in chunk.timeline_names if t not in SKIP_TIMELINES]
        columns = defaultdict(list)
        for i, name in enumerate(names):
            if ":" in name and not name.startswith("rerun."):
                columns[name.split(":", 1)[0]].append(batch.column(i))
        for archetype, cols in columns.items():
            rows = [
                r
                for r in range(batch.num_rows)
                if any(col[r].is_valid for col in cols)
            ]
            entry = entities[entity].setdefault(
                archetype, {"rows": 0, "static": chunk.is_static, "times": {}}
            )
            entry["rows"] += len(rows)
            for t in timelines:
                col = batch.column(names.index(t))
                entry["times"].setdefault(t, []).extend(
                    col[r].as_py() for r in rows if col[r].is_valid
                )
    for archetypes in entities.values():
        for entry in archetypes.values():
            for t, values in entry["times"].items():
                entry["times"][t] = sorted(values)
    return {"rerun_sdk": rr.__version__, "entities": entities}


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: rrd_summary.py FILE.rrd")
    json.dump(summarise(sys.argv[1]), sys.stdout, indent=1, sort_keys=True)
    print()


if __name__ == "__main__":
    main()
