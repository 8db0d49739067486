// Forward renderer for ras-render.
//
// Projection is the OpenCV pinhole model written directly into clip space (no GL-style
// frustum matrix), so a camera-space point (x, y, z) lands exactly at pixel
// (fx x / z + cx, fy y / z + cy) with pixel centres at +0.5, the convention of ras-scene.
// Depth testing uses reversed Z (near -> 1, far -> 0) on a Depth32Float buffer for precision,
// but the depth the caller sees is camera-space z written as f32 bits to an R32Uint target:
// that value is exact (perspective-correct interpolation of an attribute linear in camera
// space) and needs no linearisation. Depth and normals go through integer targets
// (bitcast) because float formats are not renderable on every backend (GL llvmpipe), while
// 32-bit integer formats are, and the bits read back are the same.

struct View {
    world_to_cam: mat4x4<f32>,
    // (2 fx / W, 2 cx / W - 1, -2 fy / H, 1 - 2 cy / H)
    proj: vec4<f32>,
    // z_clip = depth.x * z + depth.y (reversed Z, finite far plane)
    depth: vec4<f32>,
    // world-space camera centre
    cam_center: vec4<f32>,
    // xyz: unit direction from surface towards the sun (world); w: sun intensity
    sun: vec4<f32>,
    // x: ambient, y: headlight intensity
    light: vec4<f32>,
};

struct Object {
    // object -> world, including the similarity scale
    model: mat4x4<f32>,
    // rotation part only (uniform scale keeps normals' directions)
    normal_mat: mat4x4<f32>,
    // x: instance id
    params: vec4<u32>,
};

@group(1) @binding(0) var<uniform> object: Object;
@group(2) @binding(0) var albedo_tex: texture_2d<f32>;
@group(2) @binding(1) var albedo_sampler: sampler;

struct VsIn {
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) uv: vec2<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world_pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) uv: vec2<f32>,
    @location(4) cam_z: f32,
};

// The entry points live in shader_plain.wgsl (one view per render pass, the view uniform at
// a dynamic offset) and shader_multiview.wgsl (up to 31 views per pass, indexed by
// view_index); both call these functions so the two paths compute identical values.
fn vertex(in: VsIn, view: View) -> VsOut {
    let world = object.model * vec4<f32>(in.pos, 1.0);
    let cam = view.world_to_cam * world;
    var out: VsOut;
    out.clip = vec4<f32>(
        view.proj.x * cam.x + view.proj.y * cam.z,
        view.proj.z * cam.y + view.proj.w * cam.z,
        view.depth.x * cam.z + view.depth.y,
        cam.z,
    );
    out.world_pos = world.xyz;
    out.normal = (object.normal_mat * vec4<f32>(in.normal, 0.0)).xyz;
    out.color = in.color;
    out.uv = in.uv;
    out.cam_z = cam.z;
    return out;
}

struct Shaded {
    color: vec4<f32>,
    normal: vec3<f32>,
};

// Two-sided Lambert: the side of the surface the camera sees is decided by the geometric
// normal from screen-space derivatives (robust to inconsistent winding in generated assets);
// the interpolated normal is flipped onto that side before lighting.
fn shade(in: VsOut, view: View) -> Shaded {
    let to_cam = normalize(view.cam_center.xyz - in.world_pos);
    var ng = cross(dpdx(in.world_pos), dpdy(in.world_pos));
    let ng_len = length(ng);
    if (ng_len > 0.0) {
        ng = ng / ng_len;
    } else {
        ng = to_cam;
    }
    if (dot(ng, to_cam) < 0.0) {
        ng = -ng;
    }
    var n = in.normal;
    let n_len = length(n);
    if (n_len > 1e-12) {
        n = n / n_len;
    } else {
        n = ng;
    }
    if (dot(n, ng) < 0.0) {
        n = -n;
    }
    let tex = textureSample(albedo_tex, albedo_sampler, in.uv);
    let albedo = in.color * tex.rgb;
    let sun = view.sun.w * max(dot(n, view.sun.xyz), 0.0);
    let head = view.light.y * max(dot(n, to_cam), 0.0);
    let lit = albedo * (view.light.x + sun + head);
    var s: Shaded;
    s.color = vec4<f32>(clamp(lit, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
    s.normal = n;
    return s;
}

struct FsOut {
    @location(0) color: vec4<f32>,
    @location(1) depth: u32,
    @location(2) id: u32,
};

struct FsOutNormals {
    @location(0) color: vec4<f32>,
    @location(1) depth: u32,
    @location(2) id: u32,
    @location(3) normal: vec4<u32>,
};

fn fragment(in: VsOut, view: View) -> FsOut {
    let s = shade(in, view);
    var out: FsOut;
    out.color = s.color;
    out.depth = bitcast<u32>(in.cam_z);
    out.id = object.params.x;
    return out;
}

fn fragment_normals(in: VsOut, view: View) -> FsOutNormals {
    let s = shade(in, view);
    var out: FsOutNormals;
    out.color = s.color;
    out.depth = bitcast<u32>(in.cam_z);
    out.id = object.params.x;
    out.normal = bitcast<vec4<u32>>(vec4<f32>(s.normal, 0.0));
    return out;
}
