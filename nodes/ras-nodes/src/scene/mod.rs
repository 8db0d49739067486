//! Stage 5, assembly: the aligned objects, their scene graph and the room frame as one scene.
pub mod assemble;
pub mod duplicates;
pub mod lifted;
