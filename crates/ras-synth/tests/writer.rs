//! Rendering-backed tests: byte determinism, load round trip, re-entry, glTF validity.
//!
//! Needs a graphics adapter (lavapipe: `apt-get install mesa-vulkan-drivers libvulkan1`).

use ras_render::Renderer;
use ras_synth::{
    generate, load_scene, read_depth, read_frame, read_instances, write_scene, Preset, SynthOptions,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn renderer() -> &'static Renderer {
    static R: OnceLock<Renderer> = OnceLock::new();
    R.get_or_init(|| Renderer::new().expect("no graphics adapter (install mesa-vulkan-drivers)"))
}

fn tiny() -> SynthOptions {
    SynthOptions {
        frames: Some(6),
        width: 160,
        height: 120,
        ..Default::default()
    }
}

fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

#[test]
fn same_seed_gives_byte_identical_files_and_other_seeds_differ() {
    let tmp = tempfile::tempdir().unwrap();
    let write = |seed: u64, name: &str| {
        let out = tmp.path().join(name);
        write_scene(&generate(seed, Preset::Small, &tiny()), renderer(), &out).unwrap();
        files(&out)
    };
    let a = write(3, "a");
    let b = write(3, "b");
    let c = write(4, "c");
    assert!(a.contains_key(Path::new("frames/000005.png")));
    assert!(a.contains_key(Path::new("gt/scene.glb")));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (k, v) in &a {
        assert!(
            b[k] == *v,
            "{} differs between two runs of the same seed",
            k.display()
        );
    }
    assert_ne!(a[Path::new("gt/scene.json")], c[Path::new("gt/scene.json")]);
    assert_ne!(
        a[Path::new("frames/000000.png")],
        c[Path::new("frames/000000.png")]
    );
    // Atomic write: no temporary folders are left next to the outputs.
    let names: Vec<String> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp-")), "{names:?}");
}

#[test]
fn load_scene_round_trips_ground_truth_and_maps() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("scene");
    let scene = generate(11, Preset::Small, &tiny());
    write_scene(&scene, renderer(), &out).unwrap();
    // Rewriting over an existing scene replaces it.
    write_scene(&scene, renderer(), &out).unwrap();
    let loaded = load_scene(&out).unwrap();
    assert_eq!(loaded.frame_count(), 6);
    assert_eq!(loaded.gt.objects.len(), scene.objects.len());
    assert_eq!(loaded.gt.generator.seed, 11);
    for (c, l) in scene.cameras.iter().zip(&loaded.cameras) {
        assert_eq!(c.intrinsics, l.intrinsics);
        let d = c.world_to_camera.to_homogeneous() - l.world_to_camera.to_homogeneous();
        assert!(d.norm() < 1e-9);
    }
    for ((o, j), m) in scene
        .objects
        .iter()
        .zip(&loaded.gt.objects)
        .zip(&loaded.meshes)
    {
        assert_eq!(o.id, j.id);
        assert_eq!(o.label(), j.label);
        assert_eq!(o.relations, j.relations);
        assert!(
            (o.pose.to_matrix() - nalgebra::Matrix4::from_fn(|r, c| j.pose.matrix[r][c])).norm()
                < 1e-12
        );
        assert_eq!(o.mesh.positions, m.positions);
        assert_eq!(o.mesh.indices, m.indices);
        assert_eq!(o.mesh.colors, m.colors);
    }
    // Frame maps agree with a fresh render of the loaded ground truth.
    let structure = ras_synth::load_structure(&out).unwrap();
    assert_eq!(structure.len(), scene.structure.len());
    let poses = loaded.poses();
    let objs: Vec<ras_render::RenderObject> = structure
        .iter()
        .map(|s| ras_render::RenderObject {
            mesh: &s.mesh,
            pose: ras_scene::Sim3::identity(),
            id: s.id,
        })
        .chain(
            loaded
                .meshes
                .iter()
                .zip(&poses)
                .zip(&loaded.gt.objects)
                .map(|((m, p), j)| ras_render::RenderObject {
                    mesh: m,
                    pose: *p,
                    id: j.id,
                }),
        )
        .collect();
    let r = renderer()
        .render(
            &objs,
            &loaded.cameras[2..3],
            &ras_render::RenderOptions::default(),
        )
        .unwrap();
    let depth = read_depth(&out, 2).unwrap();
    let ids = read_instances(&out, 2).unwrap();
    let rgb = read_frame(&out, 2).unwrap();
    assert_eq!(rgb, r[0].rgb);
    assert_eq!(ids, r[0].ids);
    for (a, b) in depth.data.iter().zip(&r[0].depth.data) {
        assert!((a - b).abs() <= 0.0005 + 1e-6, "depth {a} vs {b}");
    }
    assert!(
        ids.iter().all(|&i| i != 0),
        "closed room: every pixel hits something"
    );
}

#[test]
fn small_preset_objects_leave_the_view_and_come_back() {
    let opts = SynthOptions {
        width: 160,
        height: 120,
        video: false,
        ..Default::default()
    };
    for seed in [0u64, 1, 2] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("scene");
        let scene = generate(seed, Preset::Small, &opts);
        assert_eq!(scene.cameras.len(), 120);
        write_scene(&scene, renderer(), &out).unwrap();
        let mut visible: BTreeMap<u32, Vec<bool>> = BTreeMap::new();
        for f in 0..scene.cameras.len() {
            let ids = read_instances(&out, f).unwrap();
            for o in &scene.objects {
                let n = ids.iter().filter(|&&i| i == o.id).count();
                visible.entry(o.id).or_default().push(n >= 20);
            }
        }
        // Re-entry: visible, then absent for >= 5 frames, then visible again.
        let reentries = visible
            .values()
            .filter(|v| {
                let first = v.iter().position(|&x| x);
                let last = v.iter().rposition(|&x| x);
                match (first, last) {
                    (Some(a), Some(b)) => {
                        let mut gap = 0;
                        let mut best = 0;
                        for &x in &v[a..=b] {
                            gap = if x { 0 } else { gap + 1 };
                            best = best.max(gap);
                        }
                        best >= 5
                    }
                    _ => false,
                }
            })
            .count();
        let seen = visible.values().filter(|v| v.iter().any(|&x| x)).count();
        assert!(
            reentries >= 2,
            "seed {seed}: only {reentries} objects re-enter the view"
        );
        assert!(
            seen * 4 >= scene.objects.len() * 3,
            "seed {seed}: only {seen} objects ever seen"
        );
    }
}

#[test]
fn written_glb_files_pass_the_khronos_validator() {
    let dir = std::env::var("GLTF_VALIDATOR_DIR")
        .unwrap_or_else(|_| "/tmp/gltfv/node_modules/gltf-validator".into());
    let node = std::process::Command::new("node").arg("--version").output();
    let have =
        node.is_ok_and(|o| o.status.success()) && Path::new(&dir).join("package.json").is_file();
    if !have {
        if std::env::var("RAS_SKIP_GLTF_VALIDATOR").as_deref() == Ok("1") {
            eprintln!("skipping glTF validation (RAS_SKIP_GLTF_VALIDATOR=1)");
            return;
        }
        panic!(
            "glTF validator unavailable: need `node` on PATH and the module at {dir} \
             (install: mkdir -p /tmp/gltfv && cd /tmp/gltfv && npm install \
             gltf-validator@2.0.0-dev.3.10; or set GLTF_VALIDATOR_DIR). Set \
             RAS_SKIP_GLTF_VALIDATOR=1 to skip."
        );
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("scene");
    let scene = generate(5, Preset::Small, &tiny());
    write_scene(&scene, renderer(), &out).unwrap();
    let mut glbs = vec![out.join("gt/scene.glb")];
    for e in std::fs::read_dir(out.join("gt/objects")).unwrap() {
        glbs.push(e.unwrap().path());
    }
    // Also a textured mesh, the writer's other attribute path.
    let textured = ras_scene::Mesh {
        positions: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        normals: vec![[0.0, 0.0, 1.0]; 4],
        colors: vec![],
        uvs: vec![[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]],
        indices: vec![[0, 1, 2], [0, 2, 3]],
        texture: Some(ras_scene::Image {
            width: 2,
            height: 2,
            channels: 3,
            data: vec![200; 12],
        }),
    };
    let g = ras_synth::writer::object_gltf("quad", &textured, serde_json::json!({"test": true}));
    let tpath = tmp.path().join("textured.glb");
    std::fs::write(&tpath, ras_scene::gltf::write_glb(&g).unwrap()).unwrap();
    glbs.push(tpath);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/validate_gltf.js");
    let res = std::process::Command::new("node")
        .arg(&script)
        .args(&glbs)
        .env("GLTF_VALIDATOR_DIR", &dir)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&res.stdout);
    eprintln!("{log}{}", String::from_utf8_lossy(&res.stderr));
    assert!(res.status.success(), "glTF validation failed:\n{log}");
}

#[test]
fn few_frames_show_only_room_structure() {
    // A casual video looks at things: frames where objects cover < 3% of the image (bare wall,
    // floor or ceiling) must be rare.
    let opts = SynthOptions {
        width: 80,
        height: 60,
        vertex_spacing: 0.05,
        ..Default::default()
    };
    for seed in 0..4u64 {
        let scene = generate(seed, Preset::Small, &opts);
        let objs = scene.render_objects();
        let outs = renderer()
            .render(&objs, &scene.cameras, &ras_render::RenderOptions::default())
            .unwrap();
        let bare = outs
            .iter()
            .filter(|o| {
                let objects = o.ids.iter().filter(|&&i| i > 0 && i < 1000).count();
                objects * 100 < o.ids.len() * 3
            })
            .count();
        assert!(
            bare * 5 <= outs.len(),
            "seed {seed}: {bare}/{} frames are almost bare room",
            outs.len()
        );
        eprintln!("seed {seed}: {bare}/{} bare frames", outs.len());
    }
}
