//! C3DR-Synth: procedural indoor scenes with casual-video camera paths and full ground truth.
