//! The C ABI that external node plugins build against.
