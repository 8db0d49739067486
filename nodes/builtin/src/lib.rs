//! Built-in node types of the pipeline, one per file.
