# yaml-language-server: $schema=../../docs/graph.schema.json
# The full method with Stage 4's solver served by an external plugin: `plugin.solve.umeyama`
# from `plugins/ras-plugin-umeyama` (a cdylib built against ras-types), wired exactly where the built-in
# `solve.umeyama` sits in the iteration scope. Same algorithm, same port data: the outputs are
# bit-identical to the full method's (`tests/plugins.rs`).
#   cargo build -p ras-plugin-umeyama
#   ras run --plugin target/debug/libras_plugin_umeyama.so graphs/examples/umeyama-plugin.yaml \
#       -i video=SCENE -o OUT --config configs/synthetic.yaml
version: 1
extends: ../replicate.yaml
description: "The full method with the Umeyama solver loaded from an external plugin"
replace:
  objects/align/solve: { type: plugin.solve.umeyama, inputs: { pairs: lift.pairs, pose: $pose, views: views.views, iteration: $i } }
