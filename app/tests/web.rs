//! Browser tests (wasm-pack test --headless --chrome): the scene format decodes in the browser
//! exactly as natively, burn runs on the CPU backend (ndarray) and on burn-wgpu over WebGPU, and
//! the view mapping is consistent.

use app::view::{Bounds, ViewTransform, scene_bounds};
use burn::tensor::{Device, Tensor};
use model::Scene;
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

/// A default scene as the server embeds it, written natively by `scene-transformer generate --defaults`.
const DEFAULT_SCENE: &[u8] = include_bytes!("../../static/scenes/synthetic-signalised-0.scene");

#[wasm_bindgen_test]
fn decodes_a_default_scene_in_the_browser_bit_for_bit() {
    let scene = Scene::from_binary(DEFAULT_SCENE).expect("the default scene decodes and validates");
    assert_eq!(scene.timing, model::Timing::WOMD);
    assert!(scene.av.is_some());
    assert!(!scene.agents.is_empty() && !scene.road_graph.polylines.is_empty());
    // The browser's encoder gives the very bytes the native one wrote, and JSON round-trips.
    assert_eq!(scene.to_binary(), DEFAULT_SCENE);
    assert_eq!(Scene::from_json(&scene.to_json()).expect("JSON decodes"), scene);
    // Corruption is an error, not a panic, in the browser too.
    assert!(Scene::from_binary(&DEFAULT_SCENE[..DEFAULT_SCENE.len() / 2]).is_err());
}

fn matmul_inputs(device: &Device) -> (Tensor<2>, Tensor<2>) {
    let a = Tensor::<2>::from_floats([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], device);
    let b = Tensor::<2>::from_floats([[7.0, 8.0], [9.0, 10.0], [11.0, 12.0]], device);
    (a, b)
}

/// [[1,2,3],[4,5,6]] × [[7,8],[9,10],[11,12]], by hand.
const EXPECTED: [f32; 4] = [58.0, 64.0, 139.0, 154.0];

#[wasm_bindgen_test]
async fn burn_matmul_on_the_cpu_backend() {
    #[allow(deprecated)] // ndarray is the CPU fallback the app ships; flex replaces it later
    let device = Device::ndarray();
    let (a, b) = matmul_inputs(&device);
    let out = (a.matmul(b) + 0.0).into_data_async().await.expect("CPU readback");
    assert_eq!(out.try_to_vec::<f32>().expect("f32 data"), EXPECTED);
}

#[wasm_bindgen_test]
async fn burn_matmul_on_webgpu() {
    let navigator = web_sys::window().expect("window").navigator();
    let gpu = js_sys::Reflect::get(&navigator, &"gpu".into()).expect("navigator is an object");
    assert!(
        !gpu.is_undefined(),
        "navigator.gpu is missing: start Chromium with --enable-unsafe-webgpu (app/webdriver.json)"
    );
    let device =
        Device::wgpu_options().init_async().await.expect("a WebGPU adapter (SwiftShader in headless Chromium)");
    let (a, b) = matmul_inputs(&device);
    // A chain of kernels (fused by burn), not just one matmul.
    let out = ((a.matmul(b) / 100.0).exp().log() * 100.0).into_data_async().await.expect("GPU readback");
    let got = out.try_to_vec::<f32>().expect("f32 data");
    for (g, e) in got.iter().zip(EXPECTED) {
        assert!((g - e).abs() < 1e-3 * e, "WebGPU gave {got:?}, expected {EXPECTED:?}");
    }
}

#[wasm_bindgen_test]
fn view_transform_round_trips_and_zooms_about_the_pointer() {
    let scene = Scene::from_binary(DEFAULT_SCENE).expect("decodes");
    let bounds = scene_bounds(&scene).expect("scene has content");
    let mut tf = ViewTransform::fit(bounds, 800.0, 600.0);
    // Fitting puts the whole scene on the canvas.
    for (x, y) in [(bounds.min_x, bounds.min_y), (bounds.max_x, bounds.max_y)] {
        let (sx, sy) = tf.to_screen(x, y);
        assert!((0.0..=800.0).contains(&sx) && (0.0..=600.0).contains(&sy), "({x}, {y}) → ({sx}, {sy})");
    }
    let (wx, wy) = tf.to_world(123.0, 456.0);
    tf.zoom_at(123.0, 456.0, 2.5);
    let (sx, sy) = tf.to_screen(wx, wy);
    assert!((sx - 123.0).abs() < 1e-9 && (sy - 456.0).abs() < 1e-9, "the point under the pointer stays put");
    let before = tf.to_world(10.0, 10.0);
    tf.pan(30.0, -20.0);
    let after = tf.to_world(40.0, -10.0);
    assert!((before.0 - after.0).abs() < 1e-9 && (before.1 - after.1).abs() < 1e-9, "the world follows the drag");
    let degenerate = ViewTransform::fit(Bounds { min_x: 5.0, min_y: 5.0, max_x: 5.0, max_y: 5.0 }, 800.0, 600.0);
    assert!(degenerate.scale.is_finite() && degenerate.scale <= ViewTransform::MAX_SCALE);
}
