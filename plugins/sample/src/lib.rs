//! A sample external node plugin, loaded by the tests.
