# yaml-language-server: $schema=../../docs/graph.schema.json
# Ablation `icp-align` (paper Stage 4): the full method with the iteration scope's solver replaced
# by ICP from the same T0. ICP registers the asset to the instance's lifted points and iterates to
# convergence by itself, so it solves in iteration 0 and stops the scope after it (T0 and the ICP
# pose compete on mean mask IoU, as the full method's iterates do). The matcher and the lifting
# that fed Umeyama are left unread, so the scope does not run them (`ras graph show` says so).
version: 1
extends: ../replicate.yaml
description: "Stage 4 ablation: ICP from the same T0 instead of visual alignment"
replace:
  objects/align/solve: { type: solve.icp, inputs: { asset: asset.asset, instance: $instance, pose: $pose, iteration: $i } }
