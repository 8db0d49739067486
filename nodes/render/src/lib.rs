//! Headless wgpu renderer: RGB, depth, instance ids, normals, masks.
