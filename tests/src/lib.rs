//! End-to-end tests of the ras binary and engine live in tests/tests/.
