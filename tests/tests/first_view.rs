//! The first browser view, end to end: the real server and the built app in headless Chromium.
//! Select a scene, check that exactly its agents valid at the shown step are drawn (the page's
//! report and the canvas pixels), scrub the timeline, and save screenshots.

mod support;

use std::time::Duration;
use support::{BrowserOptions, js, screenshot, start_browser, start_server, wait_for};

/// Agents of `scene` valid at `step`: what the map must draw.
fn valid_at(scene: &scene::Scene, step: usize) -> usize {
    scene.agents.iter().filter(|a| a.track.valid[step]).count()
}

/// Number of canvas pixels whose colour is within a few levels of `rgb`.
async fn pixels_of(client: &fantoccini::Client, rgb: [u8; 3]) -> u64 {
    let script = format!(
        "const c = document.querySelector('#map canvas');
         const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
         let n = 0;
         for (let i = 0; i < d.length; i += 4) {{
           if (Math.abs(d[i] - {r}) < 4 && Math.abs(d[i + 1] - {g}) < 4 && Math.abs(d[i + 2] - {b}) < 4) n++;
         }}
         return n;",
        r = rgb[0],
        g = rgb[1],
        b = rgb[2]
    );
    js(client, &script).await.as_u64().expect("pixel count")
}

/// The number of agents the map drew once the frame it drew is `scene_id` at `step`. The page
/// reports the state (`data-scene-id`, `data-step`) at once and the drawn frame (`data-drawn-frame`,
/// `data-drawn-agents`) one animation frame later, so the counts are read with the frame they belong to.
async fn drawn_agents(client: &fantoccini::Client, scene_id: &str, step: usize, what: &str) -> usize {
    let frame = format!("{scene_id}@{step}");
    wait_for(Duration::from_secs(30), what, || async {
        let v = js(
            client,
            "const m = document.getElementById('map'); return [m.dataset.sceneId, m.dataset.step, m.dataset.drawnFrame, m.dataset.drawnAgents];",
        )
        .await;
        let a = v.as_array()?;
        let state = format!("{}@{}", a[0].as_str()?, a[1].as_str()?);
        (state == frame && a[2].as_str()? == frame).then(|| a[3].as_str()?.parse::<usize>().ok()).flatten()
    })
    .await
}

/// The map's view as the page reports it: centre x, centre y (metres), scale (px per metre).
async fn view(client: &fantoccini::Client) -> (f64, f64, f64) {
    let v = js(client, "return document.getElementById('map').dataset.view;").await;
    let parts: Vec<f64> = v.as_str().expect("data-view").split(',').map(|p| p.parse().expect("a number")).collect();
    (parts[0], parts[1], parts[2])
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn selecting_a_scene_draws_its_agents_and_the_timeline_plays_it() {
    let server = start_server().await;
    let (_driver, client) = start_browser(BrowserOptions::default()).await;
    client.goto(&server.url).await.expect("open the app");

    // The list shows every served scene.
    let ids: Vec<String> = wait_for(Duration::from_secs(60), "the scene list", || async {
        let v =
            js(&client, "return [...document.querySelectorAll('#scene-list li')].map(li => li.dataset.sceneId);").await;
        let ids: Vec<String> = v.as_array()?.iter().filter_map(|x| x.as_str().map(String::from)).collect();
        (!ids.is_empty()).then_some(ids)
    })
    .await;
    let served: Vec<String> = server.scenes.iter().map(|e| e.summary.id.clone()).collect();
    assert_eq!(ids, served, "the list shows the served scenes in order");

    // Pick, among the scenes that do not open by themselves, the one with the richest road graph.
    let target = ids
        .iter()
        .skip(1)
        .max_by_key(|id| server.scenes.get(id).map_or(0, |e| e.scene.road_graph.polylines.len()))
        .unwrap_or(&ids[0])
        .clone();
    let entry = server.scenes.get(&target).expect("listed scene is served");
    client
        .find(fantoccini::Locator::Css(&format!("#scene-list li[data-scene-id='{target}']")))
        .await
        .expect("scene entry")
        .click()
        .await
        .expect("click the scene");

    let current = entry.scene.timing.current_step;
    let drawn = drawn_agents(&client, &target, current, "the selected scene to be drawn").await;
    assert_eq!(drawn, valid_at(&entry.scene, current), "every agent valid at the current step is drawn, no other");

    // The canvas really holds them: vehicle blue and the AV's colour are on it.
    assert!(pixels_of(&client, [0x4c, 0x9b, 0xe8]).await > 50, "vehicles drawn in blue");
    assert!(pixels_of(&client, [0xe8, 0x45, 0x7c]).await > 5, "the AV drawn in its colour");
    screenshot(&client, "first-view-current-step").await;

    // Scrub to the last step: the drawn agents follow the ground truth of that step.
    let last = entry.scene.timing.num_steps - 1;
    js(
        &client,
        &format!(
            "const t = document.getElementById('timeline'); t.value = '{last}';
             t.dispatchEvent(new Event('input', {{ bubbles: true }})); return true;"
        ),
    )
    .await;
    let drawn_last = drawn_agents(&client, &target, last, "the last step to be drawn").await;
    assert_eq!(drawn_last, valid_at(&entry.scene, last));
    let label = js(&client, "return document.getElementById('step-label').textContent;").await;
    assert!(label.as_str().is_some_and(|l| l.contains("future")), "the label says the step is in the future: {label}");
    screenshot(&client, "first-view-last-step").await;

    // Play from the start: the step advances by itself.
    js(&client, "const t = document.getElementById('timeline'); t.value = '0'; t.dispatchEvent(new Event('input', { bubbles: true })); document.getElementById('play').click(); return true;").await;
    wait_for(Duration::from_secs(10), "playback to advance", || async {
        let v = js(&client, "return document.getElementById('map').dataset.step;").await;
        (v.as_str()?.parse::<usize>().ok()? >= 5).then_some(())
    })
    .await;

    js(&client, "document.getElementById('play').click(); return true;").await;

    // Drag pans: the world point under the pointer follows it (a 120 px drag to the right moves the
    // view centre 120 / scale metres to the left).
    let (cx, cy, scale) = view(&client).await;
    js(
        &client,
        "const c = document.querySelector('#map canvas'); const r = c.getBoundingClientRect();
         const x = r.left + r.width / 2, y = r.top + r.height / 2;
         const ev = (type, dx) => c.dispatchEvent(new PointerEvent(type, { pointerId: 1, isPrimary: true,
           clientX: x + dx, clientY: y, bubbles: true, cancelable: true }));
         ev('pointerdown', 0); ev('pointermove', 60); ev('pointermove', 120); ev('pointerup', 120); return true;",
    )
    .await;
    let (px, py, pscale) = view(&client).await;
    assert!(
        (cx - 120.0 / scale - px).abs() < 1e-3 && (cy - py).abs() < 1e-3 && pscale == scale,
        "pan: {cx},{cy} → {px},{py}"
    );

    // Wheel zooms in about the pointer, and the picture changes.
    let before = pixels_of(&client, [0x4c, 0x9b, 0xe8]).await;
    js(&client, "const c = document.querySelector('#map canvas'); const r = c.getBoundingClientRect(); c.dispatchEvent(new WheelEvent('wheel', { deltaY: -600, clientX: r.left + r.width / 2, clientY: r.top + r.height / 2, bubbles: true, cancelable: true })); return true;").await;
    let (_, _, zscale) = view(&client).await;
    assert!(zscale > 2.0 * pscale, "wheel up zooms in: scale {pscale} → {zscale}");
    wait_for(Duration::from_secs(10), "the zoomed frame", || async {
        let after = pixels_of(&client, [0x4c, 0x9b, 0xe8]).await;
        (after != before).then_some(())
    })
    .await;
    screenshot(&client, "first-view-zoomed").await;

    // Double-click fits the scene again.
    js(&client, "document.querySelector('#map canvas').dispatchEvent(new MouseEvent('dblclick', { bubbles: true })); return true;").await;
    let fitted = view(&client).await;
    assert!((fitted.0 - cx).abs() < 1e-3 && (fitted.2 - scale).abs() < 1e-6, "fit restores the first view");

    client.close().await.expect("close the session");
}
