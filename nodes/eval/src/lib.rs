//! C3DR evaluation (work in progress).
