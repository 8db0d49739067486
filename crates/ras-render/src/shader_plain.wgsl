// One view per render pass: the view's uniform is bound at a dynamic offset.

@group(0) @binding(0) var<uniform> view: View;

@vertex
fn vs_main(in: VsIn) -> VsOut {
    return vertex(in, view);
}

@fragment
fn fs_main(in: VsOut) -> FsOut {
    return fragment(in, view);
}

@fragment
fn fs_main_normals(in: VsOut) -> FsOutNormals {
    return fragment_normals(in, view);
}
