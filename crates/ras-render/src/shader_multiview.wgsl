// Multiview: one render pass draws every object once into up to 31 array layers; the driver
// replays each draw per layer with view_index set, so encoding cost no longer grows with the
// number of views. The array length must match MULTIVIEW_MAX_VIEWS in lib.rs (one slot spare).

@group(0) @binding(0) var<uniform> views: array<View, 32>;

@vertex
fn vs_main(in: VsIn, @builtin(view_index) vi: u32) -> VsOut {
    return vertex(in, views[vi]);
}

@fragment
fn fs_main(in: VsOut, @builtin(view_index) vi: u32) -> FsOut {
    return fragment(in, views[vi]);
}

@fragment
fn fs_main_normals(in: VsOut, @builtin(view_index) vi: u32) -> FsOutNormals {
    return fragment_normals(in, views[vi]);
}
