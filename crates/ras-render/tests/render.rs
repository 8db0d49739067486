//! Integration tests for ras-render: golden images, depth against a CPU ray cast, projection,
//! masks/ids, textures, batching. All tests need an adapter (lavapipe in CI) and fail if none.

mod common;

use common::*;
use nalgebra::{Point3, UnitQuaternion, Vector3};
use ras_render::{Lighting, RenderObject, RenderOptions, RenderOutput};
use ras_scene::{Camera, Image, Intrinsics, Mesh, Sim3};
use std::path::PathBuf;

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn save_png(path: &std::path::Path, img: &Image) {
    image::save_buffer(
        path,
        &img.data,
        img.width,
        img.height,
        image::ExtendedColorType::Rgb8,
    )
    .unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
}

/// Compares against `tests/golden/<name>.png`; `RAS_UPDATE_GOLDEN=1` rewrites it instead.
/// Tolerance allows lavapipe-vs-GPU rasterisation differences: mean absolute difference under
/// 2 levels and fewer than 1% of pixels off by more than 16 in any channel.
fn check_golden(name: &str, img: &Image) {
    let path = golden_dir().join(format!("{name}.png"));
    if std::env::var("RAS_UPDATE_GOLDEN").is_ok_and(|v| v == "1") {
        std::fs::create_dir_all(golden_dir()).expect("create golden dir");
        save_png(&path, img);
        eprintln!("updated {}", path.display());
        return;
    }
    let golden = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "missing golden {} ({e}); run with RAS_UPDATE_GOLDEN=1",
                path.display()
            )
        })
        .to_rgb8();
    assert_eq!(
        (golden.width(), golden.height()),
        (img.width, img.height),
        "{name}: size differs from golden"
    );
    let (mut sum, mut bad) = (0u64, 0usize);
    for (g, a) in golden
        .as_raw()
        .chunks_exact(3)
        .zip(img.data.chunks_exact(3))
    {
        let mut worst = 0;
        for k in 0..3 {
            let d = (g[k] as i32 - a[k] as i32).unsigned_abs();
            sum += d as u64;
            worst = worst.max(d);
        }
        bad += (worst > 16) as usize;
    }
    let px = (img.width * img.height) as usize;
    let mean = sum as f64 / (px * 3) as f64;
    let frac = bad as f64 / px as f64;
    if mean >= 2.0 || frac >= 0.01 {
        let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}.actual.png"));
        save_png(&out, img);
        panic!(
            "{name}: mean abs diff {mean:.3}, {:.2}% pixels off by >16; actual written to {}",
            frac * 100.0,
            out.display()
        );
    }
}

fn scene() -> Vec<(Mesh, Sim3, u32)> {
    let cube = coloured_cube();
    let floor = floor_plane(2.0, [0.55, 0.5, 0.45]);
    let small = uniform_box([-0.25, -0.25, 0.0], [0.25, 0.25, 0.5], [0.9, 0.6, 0.2]);
    vec![
        (
            cube,
            Sim3::new(
                1.0,
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4),
                Vector3::zeros(),
            ),
            1,
        ),
        (floor, Sim3::identity(), 2),
        (
            small,
            Sim3::new(
                0.8,
                UnitQuaternion::from_euler_angles(0.0, 0.0, -0.3),
                Vector3::new(0.9, -1.1, 0.0),
            ),
            3,
        ),
    ]
}

fn objects(s: &[(Mesh, Sim3, u32)]) -> Vec<RenderObject<'_>> {
    s.iter()
        .map(|(m, p, id)| RenderObject {
            mesh: m,
            pose: *p,
            id: *id,
        })
        .collect()
}

fn render_one(objs: &[RenderObject], cam: &Camera, opts: &RenderOptions) -> RenderOutput {
    let mut out = renderer()
        .render(objs, std::slice::from_ref(cam), opts)
        .expect("render");
    assert_eq!(out.len(), 1);
    out.remove(0)
}

#[test]
fn golden_cube_and_plane() {
    let s = scene();
    let opts = RenderOptions {
        background: [0.2, 0.25, 0.3],
        want_normals: true,
        ..Default::default()
    };
    let out = render_one(&objects(&s), &test_camera(128, 96), &opts);
    assert_eq!(
        (out.rgb.width, out.rgb.height, out.rgb.channels),
        (128, 96, 3)
    );
    check_golden("cube_plane", &out.rgb);
    // Normals as colours (n * 0.5 + 0.5), background black.
    let normals = out.normals.as_ref().expect("normals requested");
    let mut vis = Image::new(128, 96, 3);
    for (px, n) in vis.data.chunks_exact_mut(3).zip(normals) {
        if n.iter().any(|v| *v != 0.0) {
            for k in 0..3 {
                px[k] = ((n[k] * 0.5 + 0.5) * 255.0).round() as u8;
            }
        }
    }
    check_golden("cube_plane_normals", &vis);
}

#[test]
fn golden_textured_quad() {
    let quad = textured_quad(0.5, quadrant_texture());
    let cam = Camera::look_at(
        Intrinsics::from_fov(128, 96, 50.0),
        Point3::new(0.6, -2.0, 0.9),
        Point3::new(0.0, 0.0, 0.5),
        Vector3::z(),
    );
    let objs = [RenderObject {
        mesh: &quad,
        pose: Sim3::identity(),
        id: 7,
    }];
    let out = render_one(&objs, &cam, &RenderOptions::default());
    check_golden("textured_quad", &out.rgb);
}

#[test]
fn depth_and_ids_match_cpu_ray_cast() {
    let s = scene();
    let cam = Camera::look_at(
        Intrinsics {
            width: 96,
            height: 72,
            fx: 80.0,
            fy: 84.0,
            cx: 50.3,
            cy: 33.7,
        },
        Point3::new(2.6, -2.1, 1.9),
        Point3::new(0.1, 0.0, 0.5),
        Vector3::z(),
    );
    let out = render_one(&objs_ref(&s), &cam, &RenderOptions::default());
    let world: Vec<_> = s
        .iter()
        .map(|(m, p, id)| (world_triangles(m, p), *id))
        .collect();
    let cpu = ray_cast(&world, &cam);
    let (w, h) = (96usize, 72usize);
    let inside = interior(&cpu.ids, w, h);
    let mut checked = 0;
    let mut id_mismatch_edges = 0;
    for (i, &is_inside) in inside.iter().enumerate() {
        if !is_inside {
            id_mismatch_edges += (cpu.ids[i] != out.ids[i]) as usize;
            continue;
        }
        checked += 1;
        assert_eq!(out.ids[i], cpu.ids[i], "id at pixel {} {}", i % w, i / w);
        if cpu.ids[i] == 0 {
            assert_eq!(out.depth.data[i], 0.0, "background depth must be 0");
            continue;
        }
        let z = cpu.depth[i];
        // A pixel's footprint at depth z is z / fx; a sloped surface spreads that along z.
        let tol = z / cam.intrinsics.fx * cpu.slope[i].max(1.0) * 0.5 + 1e-4;
        let err = (out.depth.data[i] as f64 - z).abs();
        assert!(
            err <= tol,
            "depth at pixel {} {}: gpu {} cpu {z} (tol {tol})",
            i % w,
            i / w,
            out.depth.data[i]
        );
    }
    assert!(checked > w * h / 2, "too few interior pixels: {checked}");
    // Silhouette disagreements are limited to a thin band.
    assert!(
        id_mismatch_edges < w * h / 50,
        "{id_mismatch_edges} edge pixels disagree"
    );
}

fn objs_ref(s: &[(Mesh, Sim3, u32)]) -> Vec<RenderObject<'_>> {
    objects(s)
}

#[test]
fn point_projects_where_camera_project_says() {
    // Non-square pixels, off-centre principal point, tilted camera.
    let k = Intrinsics {
        width: 160,
        height: 120,
        fx: 150.0,
        fy: 140.0,
        cx: 71.3,
        cy: 66.9,
    };
    let cam = Camera::look_at(
        k,
        Point3::new(1.5, -3.0, 2.0),
        Point3::new(0.2, 0.1, 0.3),
        Vector3::new(0.1, 0.0, 1.0).normalize(),
    );
    for &p in &[
        Point3::new(0.2, 0.1, 0.3),
        Point3::new(-0.4, 0.5, 0.9),
        Point3::new(0.7, -0.2, 0.0),
    ] {
        let (u, v, z) = cam.project(&p);
        // A square of +-1.4 px around the projection, parallel to the image plane: exactly
        // the pixels whose centres lie within 1.4 px of (u, v) in both axes must be covered.
        let r = 1.4;
        let corners =
            [(-r, -r), (r, -r), (r, r), (-r, r)].map(|(du, dv)| cam.unproject(u + du, v + dv, z));
        let mesh = Mesh {
            positions: corners
                .iter()
                .map(|c| [c.x as f32, c.y as f32, c.z as f32])
                .collect(),
            indices: vec![[0, 1, 2], [0, 2, 3]],
            ..Default::default()
        };
        let objs = [RenderObject {
            mesh: &mesh,
            pose: Sim3::identity(),
            id: 5,
        }];
        let out = render_one(&objs, &cam, &RenderOptions::default());
        let mut expected = Vec::new();
        let mut got = Vec::new();
        for y in 0..k.height {
            for x in 0..k.width {
                let (pu, pv) = (x as f64 + 0.5, y as f64 + 0.5);
                if (pu - u).abs() < r && (pv - v).abs() < r {
                    expected.push((x, y));
                }
                let i = (y * k.width + x) as usize;
                if out.ids[i] == 5 {
                    got.push((x, y));
                    let d = out.depth.data[i] as f64;
                    assert!((d - z).abs() < 1e-4 * z, "depth {d} vs {z}");
                }
            }
        }
        assert_eq!(expected.len(), 9, "test square must cover a 3x3 block");
        assert_eq!(got, expected, "coverage around projected point ({u}, {v})");
    }
}

#[test]
fn masks_and_ids_per_object() {
    let front = uniform_box([-0.3, -0.3, 0.0], [0.3, 0.3, 0.6], [0.8, 0.2, 0.2]);
    let back = uniform_box([-0.5, -0.5, 0.0], [0.5, 0.5, 1.0], [0.2, 0.2, 0.8]);
    let cam = Camera::look_at(
        Intrinsics::from_fov(120, 90, 60.0),
        Point3::new(0.0, -4.0, 0.6),
        Point3::new(0.0, 0.0, 0.5),
        Vector3::z(),
    );
    let objs = [
        RenderObject {
            mesh: &front,
            pose: Sim3::new(
                1.0,
                UnitQuaternion::identity(),
                Vector3::new(0.0, -1.2, 0.0),
            ),
            id: 11,
        },
        RenderObject {
            mesh: &back,
            pose: Sim3::identity(),
            id: 42,
        },
    ];
    let both = render_one(&objs, &cam, &RenderOptions::default());
    let front_only = render_one(&objs[..1], &cam, &RenderOptions::default());
    let back_only = render_one(&objs[1..], &cam, &RenderOptions::default());
    let m11 = both.mask(11);
    let m42 = both.mask(42);
    assert!(m11.area() > 100 && m42.area() > 100);
    assert_eq!(both.mask(99).area(), 0, "absent id has an empty mask");
    assert!(both.ids.iter().all(|&i| [0, 11, 42].contains(&i)));
    // Front object is unoccluded: same mask alone and together.
    assert_eq!(m11, front_only.mask(11));
    // The back object's visible mask is its solo mask minus the front one.
    let back_solo = back_only.mask(42);
    for i in 0..m42.data.len() {
        let expect = back_solo.data[i] == 1 && m11.data[i] == 0;
        assert_eq!(m42.data[i] == 1, expect, "pixel {i}");
    }
    // The union of masks is the foreground, which is where depth is positive.
    let fg = both.foreground();
    assert_eq!(fg.area(), m11.area() + m42.area());
    for i in 0..fg.data.len() {
        assert_eq!(fg.data[i] == 1, both.depth.data[i] > 0.0);
    }
    // The front object is nearer wherever it is visible.
    for i in 0..fg.data.len() {
        if m11.data[i] == 1 && back_solo.data[i] == 1 {
            assert!(both.depth.data[i] < back_only.depth.data[i]);
        }
    }
}

#[test]
fn texture_is_sampled_with_gltf_uv_orientation() {
    let quad = textured_quad(0.5, quadrant_texture());
    // Camera straight in front of the quad centre, looking +y.
    let k = Intrinsics::from_fov(100, 100, 40.0);
    let cam = Camera::look_at(
        k,
        Point3::new(0.0, -2.0, 0.5),
        Point3::new(0.0, 0.0, 0.5),
        Vector3::z(),
    );
    let objs = [RenderObject {
        mesh: &quad,
        pose: Sim3::identity(),
        id: 1,
    }];
    let opts = RenderOptions {
        light: Lighting::unlit(),
        ..Default::default()
    };
    let out = render_one(&objs, &cam, &opts);
    // Quadrant centres in world space: (+-0.25, 0, 0.5 +- 0.25).
    let expect = [
        ((-0.25, 0.75), [230u8, 20, 20]),
        ((0.25, 0.75), [20, 200, 40]),
        ((-0.25, 0.25), [30, 40, 220]),
        ((0.25, 0.25), [250, 250, 250]),
    ];
    for ((x, z), colour) in expect {
        let (u, v, _) = cam.project(&Point3::new(x, 0.0, z));
        let px = out.rgb.pixel(u as u32, v as u32);
        for c in 0..3 {
            assert!(
                (px[c] as i32 - colour[c] as i32).abs() <= 2,
                "quadrant at ({x}, {z}) pixel ({u:.1}, {v:.1}): got {px:?}, want {colour:?}"
            );
        }
    }
    // Grey-only textures and RGBA textures are accepted too.
    let mut grey = Image::new(2, 2, 1);
    grey.data = vec![128; 4];
    let mut mesh = textured_quad(0.5, grey);
    assert!(renderer().upload(&mesh).is_ok());
    mesh.texture = Some(Image::new(2, 2, 4));
    assert!(renderer().upload(&mesh).is_ok());
    mesh.uvs.clear();
    assert!(
        renderer().upload(&mesh).is_err(),
        "texture without uvs is an error"
    );
}

#[test]
fn batched_views_match_single_renders_and_handles_are_reusable() {
    let s = scene();
    let r = renderer();
    let handles: Vec<_> = s
        .iter()
        .map(|(m, p, id)| (r.upload(m).expect("upload"), *p, *id))
        .collect();
    let cams: Vec<Camera> = (0..5)
        .map(|i| {
            let a = i as f64 * 0.9;
            Camera::look_at(
                Intrinsics::from_fov(64, 48, 70.0),
                Point3::new(3.0 * a.cos(), 3.0 * a.sin(), 1.8),
                Point3::new(0.0, 0.0, 0.4),
                Vector3::z(),
            )
        })
        .collect();
    let opts = RenderOptions {
        want_normals: true,
        ..Default::default()
    };
    let batch = r.render_handles(&handles, &cams, &opts).expect("batch");
    assert_eq!(batch.len(), cams.len());
    for (i, cam) in cams.iter().enumerate() {
        let single = r
            .render_handles(&handles, std::slice::from_ref(cam), &opts)
            .expect("single");
        assert_eq!(
            single[0], batch[i],
            "view {i} differs between batch and single"
        );
    }
    // Without RGB: depth and ids unchanged, rgb empty.
    let no_rgb = RenderOptions {
        want_rgb: false,
        ..Default::default()
    };
    let d = r
        .render_handles(&handles, &cams[..2], &no_rgb)
        .expect("depth only");
    assert_eq!(d[1].depth, batch[1].depth);
    assert_eq!(d[1].ids, batch[1].ids);
    assert!(d[1].rgb.data.is_empty() && d[1].normals.is_none());
}

#[test]
fn options_size_rescales_intrinsics() {
    let s = scene();
    let cam = test_camera(128, 96);
    let half = RenderOptions {
        width: 64,
        height: 48,
        ..Default::default()
    };
    let a = render_one(&objects(&s), &cam, &half);
    let scaled = Camera {
        intrinsics: cam.intrinsics.scaled(64, 48),
        ..cam
    };
    let b = render_one(&objects(&s), &scaled, &RenderOptions::default());
    assert_eq!((a.width(), a.height()), (64, 48));
    assert_eq!(a, b);
}

#[test]
fn invalid_requests_are_errors() {
    let cube = coloured_cube();
    let cam = test_camera(32, 24);
    let bad_id = [RenderObject {
        mesh: &cube,
        pose: Sim3::identity(),
        id: 0,
    }];
    assert!(renderer()
        .render(&bad_id, &[cam], &RenderOptions::default())
        .is_err());
    let odd = RenderOptions {
        width: 10,
        ..Default::default()
    };
    assert!(renderer().render(&[], &[cam], &odd).is_err());
    // An empty scene renders background only.
    let out = render_one(&[], &cam, &RenderOptions::default());
    assert!(out.ids.iter().all(|&i| i == 0) && out.depth.data.iter().all(|&d| d == 0.0));
}

#[test]
fn renders_concurrently_from_threads() {
    let s = scene();
    let cam = test_camera(48, 36);
    let reference = render_one(&objects(&s), &cam, &RenderOptions::default());
    std::thread::scope(|scope| {
        for _ in 0..4 {
            scope.spawn(|| {
                for _ in 0..3 {
                    let out = render_one(&objects(&s), &cam, &RenderOptions::default());
                    assert_eq!(out, reference);
                }
            });
        }
    });
}

#[test]
fn many_small_batches_and_mixed_sizes_match_single_renders() {
    // A tiny readback budget forces one view per batch, exercising the double-buffered
    // pipeline (batch k converted while k + 1 renders); sizes alternate to force target
    // switches between consecutive batches.
    let r = ras_render::Renderer::with_config(ras_render::RendererConfig {
        readback_budget_bytes: 1,
        ..Default::default()
    })
    .expect("renderer");
    let s = scene();
    let handles: Vec<_> = s
        .iter()
        .map(|(m, p, id)| (r.upload(m).expect("upload"), *p, *id))
        .collect();
    let cams: Vec<Camera> = (0..6)
        .map(|i| {
            let a = i as f64 * 1.1;
            let (w, h) = if i % 3 == 2 { (40, 30) } else { (56, 42) };
            Camera::look_at(
                Intrinsics::from_fov(w, h, 65.0),
                Point3::new(3.2 * a.cos(), 3.2 * a.sin(), 1.6),
                Point3::new(0.0, 0.0, 0.4),
                Vector3::z(),
            )
        })
        .collect();
    let opts = RenderOptions::default();
    let batch = r.render_handles(&handles, &cams, &opts).expect("batch");
    assert_eq!(batch.len(), cams.len());
    // Reference from the shared renderer (default budget, one call per view).
    let objs = objects(&s);
    for (i, cam) in cams.iter().enumerate() {
        let single = render_one(&objs, cam, &opts);
        assert_eq!(
            (batch[i].width(), batch[i].height()),
            (cam.intrinsics.width, cam.intrinsics.height)
        );
        assert_eq!(single, batch[i], "view {i}");
    }
    // A handle from another renderer is refused, not a GPU validation panic.
    let foreign = (
        renderer().upload(&s[0].0).expect("upload"),
        Sim3::identity(),
        1,
    );
    assert!(r.render_handles(&[foreign], &cams[..1], &opts).is_err());
}

#[test]
fn minified_textures_are_filtered_not_aliased() {
    // 256x256 one-texel checker on a quad ~20 px wide: with mipmaps every pixel sees the
    // linear-light average (sRGB ~188); point sampling would give speckled 0/255.
    let mut tex = Image::new(256, 256, 1);
    for y in 0..256usize {
        for x in 0..256usize {
            tex.data[y * 256 + x] = if (x + y) % 2 == 0 { 255 } else { 0 };
        }
    }
    let quad = textured_quad(0.5, tex);
    let k = Intrinsics::from_fov(64, 64, 40.0);
    let cam = Camera::look_at(
        k,
        Point3::new(0.0, -5.0, 0.5),
        Point3::new(0.0, 0.0, 0.5),
        Vector3::z(),
    );
    let objs = [RenderObject {
        mesh: &quad,
        pose: Sim3::identity(),
        id: 1,
    }];
    let out = render_one(
        &objs,
        &cam,
        &RenderOptions {
            light: Lighting::unlit(),
            ..Default::default()
        },
    );
    let inside = interior(&out.ids, 64, 64);
    let vals: Vec<f64> = (0..64 * 64)
        .filter(|&i| inside[i] && out.ids[i] == 1)
        .map(|i| out.rgb.data[i * 3] as f64)
        .collect();
    assert!(vals.len() > 100, "quad too small: {}", vals.len());
    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
    let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / vals.len() as f64;
    assert!((mean - 188.0).abs() < 12.0, "mean {mean}");
    assert!(var.sqrt() < 12.0, "std {}", var.sqrt());
}

/// Six views of the test scene at two sizes (sizes change between batches).
fn orbit(n: usize) -> Vec<Camera> {
    (0..n)
        .map(|i| {
            let a = i as f64 * 0.7;
            let (w, h) = if i % 4 == 3 { (40, 30) } else { (48, 36) };
            Camera::look_at(
                Intrinsics::from_fov(w, h, 65.0),
                Point3::new(3.0 * a.cos(), 3.0 * a.sin(), 1.7),
                Point3::new(0.0, 0.0, 0.4),
                Vector3::z(),
            )
        })
        .collect()
}

#[test]
fn stream_and_recycled_outputs_match_owned_outputs() {
    // A small budget splits the call into several batches, so the helper-thread pipeline and
    // the recycling of readback buffers (fewer buffers than batches) are exercised.
    for readback_buffers in [1, 3] {
        let r = ras_render::Renderer::with_config(ras_render::RendererConfig {
            readback_budget_bytes: 40_000,
            readback_buffers,
            ..Default::default()
        })
        .expect("renderer");
        let s = scene();
        let handles: Vec<_> = s
            .iter()
            .map(|(m, p, id)| (r.upload(m).expect("upload"), *p, *id))
            .collect();
        let cams = orbit(9);
        for opts in [
            RenderOptions::default(),
            RenderOptions {
                want_rgb: false,
                want_normals: true,
                ..Default::default()
            },
        ] {
            let owned = r.render_handles(&handles, &cams, &opts).expect("owned");
            let mut order = Vec::new();
            let mut streamed = Vec::new();
            r.render_stream(&handles, &cams, &opts, |i, f| {
                order.push(i);
                assert_eq!(
                    (f.width(), f.height()),
                    (owned[i].width(), owned[i].height())
                );
                assert_eq!(f.has_rgb(), opts.want_rgb);
                assert_eq!(f.has_normals(), opts.want_normals);
                for y in 0..f.height() {
                    let w = f.width() as usize;
                    let row = y as usize * w..(y as usize + 1) * w;
                    assert_eq!(f.ids_row(y), &owned[i].ids[row.clone()]);
                    assert_eq!(f.depth_row(y), &owned[i].depth.data[row]);
                }
                streamed.push(f.to_output());
            })
            .expect("stream");
            assert_eq!(order, (0..cams.len()).collect::<Vec<_>>(), "stream order");
            assert_eq!(streamed, owned, "stream vs owned");

            let par = std::sync::Mutex::new(vec![None; cams.len()]);
            r.render_stream_par(&handles, &cams, &opts, |i, f| {
                par.lock().unwrap()[i] = Some(f.to_output());
            })
            .expect("stream_par");
            let par: Vec<RenderOutput> = par.into_inner().unwrap().into_iter().flatten().collect();
            assert_eq!(par, owned, "stream_par vs owned");

            // Recycled outputs: first filled by a different request (other sizes, more
            // frames), then overwritten; the result must not depend on what was there.
            let mut recycled = r
                .render_handles(&handles, &orbit(12)[1..], &RenderOptions::default())
                .expect("owned");
            r.render_handles_into(&handles, &cams, &opts, &mut recycled)
                .expect("into");
            assert_eq!(recycled, owned, "render_handles_into vs owned");
        }
    }
}

#[test]
fn zero_readback_buffers_is_an_error() {
    assert!(
        ras_render::Renderer::with_config(ras_render::RendererConfig {
            readback_buffers: 0,
            ..Default::default()
        })
        .is_err()
    );
}
