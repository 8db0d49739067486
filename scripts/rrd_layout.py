#!/usr/bin/env python3
"""Writes a rerun blueprint (viewer layout) for ras recordings: python3 scripts/rrd_layout.py OUT/layout.rbl,
then `rerun OUT/run.rrd OUT/layout.rbl`. A 3D view of `/` (cameras, keyframes, fragments, room, final
scene), the frame with its track masks, the alignment IoU plot and the discovery log."""
import sys

import rerun.blueprint as rrb

bp = rrb.Blueprint(
    rrb.Horizontal(
        rrb.Spatial3DView(name="world: cameras, fragments, final scene", origin="/",
                          contents=["/stage1/frames/**", "/stage1/keyframes/cameras", "/stage2/dedup/fragments/**", "/stage5/room/**", "/scene/**", "- /stage1/frames/depth/**"]),
        rrb.Vertical(
            rrb.Spatial2DView(name="frame + track masks", origin="/stage1/frames/image"),
            rrb.TimeSeriesView(name="alignment: mask IoU per iterate", origin="/stage4/objects"),
            rrb.TextLogView(name="discovery", origin="/stage1/discovery"),
        ),
        column_shares=[3, 2],
    ),
    rrb.TimePanel(state="collapsed"),
    rrb.BlueprintPanel(state="collapsed"),
    rrb.SelectionPanel(state="collapsed"),
)
bp.save("replicate_any_scene", sys.argv[1])
