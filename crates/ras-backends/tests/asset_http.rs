//! The `sam3d-http` client against the project's own service script in `--fake` mode.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

use ras_backends::asset_http::{Sam3dHttp, Sam3dHttpConfig};
use ras_backends::{AssetGenerator, BackendError};
use ras_scene::{Image, Mask};

struct Service(Child, u16);

impl Drop for Service {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start() -> Service {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scripts/sam3d_service.py"
    );
    let mut child = Command::new("python3")
        .args([script, "--fake", "--port", "0"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 is needed for this test");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let port = line
        .trim()
        .strip_prefix("listening on ")
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("unexpected service output {line:?}"));
    Service(child, port)
}

#[test]
fn generates_an_asset_posed_on_the_masked_point_map() {
    let svc = start();
    let client = Sam3dHttp::new(Sam3dHttpConfig {
        url: format!("http://127.0.0.1:{}", svc.1),
        timeout_s: 30.0,
    });
    let (w, h) = (16u32, 12u32);
    let image = Image::new(w, h, 3);
    let mut mask = Mask::new(w, h);
    let mut points = vec![[0f32; 3]; (w * h) as usize];
    for y in 4..8 {
        for x in 5..10 {
            mask.data[(y * w + x) as usize] = 1;
            points[(y * w + x) as usize] = [x as f32 * 0.1, y as f32 * 0.1, 2.0];
        }
    }
    let asset = client.generate(&image, &mask, Some(&points)).unwrap();
    assert_eq!(asset.mesh.positions.len(), 8);
    assert_eq!(asset.mesh.indices.len(), 12);
    // Centre of the masked points is (0.7, 0.55, 2.0); extent 0.4 -> scale 0.4, origin shifted
    // half a size "down" (+y in the camera) to the cube's bottom.
    let t = asset.object_to_camera;
    assert!((t.scale - 0.4).abs() < 1e-6, "{t:?}");
    assert!(
        (t.translation - nalgebra::Vector3::new(0.7, 0.75, 2.0)).norm() < 1e-5,
        "{t:?}"
    );
    // Canonical up (+y) maps to camera up (-y).
    let up = t.rotation * nalgebra::Vector3::y();
    assert!((up + nalgebra::Vector3::y()).norm() < 1e-9);
}

#[test]
fn service_errors_and_a_missing_service_are_clear() {
    let svc = start();
    let client = Sam3dHttp::new(Sam3dHttpConfig {
        url: format!("http://127.0.0.1:{}", svc.1),
        timeout_s: 30.0,
    });
    // The service refuses a mask that does not match the image, and says why.
    let err = client
        .generate(&Image::new(4, 4, 3), &Mask::new(3, 3), None)
        .unwrap_err();
    assert!(
        matches!(err, BackendError::Http { .. })
            && err.to_string().contains("mask is 3x3 but the image is 4x4"),
        "{err}"
    );
    drop(svc);
    let down = Sam3dHttp::new(Sam3dHttpConfig {
        url: "http://127.0.0.1:9".into(),
        timeout_s: 5.0,
    });
    let err = down
        .generate(&Image::new(4, 4, 3), &Mask::new(4, 4), None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("sam3d-http")
            && err.contains("127.0.0.1:9")
            && err.contains("sam3d_service.py"),
        "{err}"
    );
}

#[test]
fn health_names_the_adapter_or_says_how_to_start_the_service() {
    let svc = start();
    let client = Sam3dHttp::new(Sam3dHttpConfig {
        url: format!("http://127.0.0.1:{}/", svc.1),
        timeout_s: 30.0,
    });
    assert_eq!(client.health().unwrap(), "fake");
    drop(svc);
    let err = Sam3dHttp::new(Sam3dHttpConfig {
        url: "http://127.0.0.1:9".into(),
        timeout_s: 5.0,
    })
    .health()
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("127.0.0.1:9/v1/health") && err.contains("sam3d_service.py --port"),
        "{err}"
    );
}
