# Like synthetic.yaml, but alignment uses the real classical matcher (no weights) instead of the simulated one.
extends: synthetic.yaml
backends: { match: { backend: classical } }
