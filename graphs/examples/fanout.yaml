# yaml-language-server: $schema=../../docs/graph.schema.json
version: 1
description: Engine demo — a fan-out over a list, a slow node per element, and a sum.
params: { n: 5, offset: 10 }
nodes:
  items: { type: debug.range, params: { n: $n } }
  base:  { type: debug.constant, params: { value: $offset } }
  each:
    map: items.list
    as: item
    nodes:
      shifted: { type: debug.add, inputs: { a: $item, b: base.out } }
      slow:    { type: debug.delay, inputs: { x: shifted.out }, params: { ms: 200 } }
    outputs: { value: slow.out }
  total: { type: debug.sum, inputs: { items: each.value } }
outputs: { total: total.out, values: each.value }
