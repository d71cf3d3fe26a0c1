//! The researcher's own dataset file, in the page: the WOMD Scenario file of `../shared/data`
//! dropped on the page (corrupt copies opened through its file input), listed and imported by
//! the importer worker (no upload: the server never sees it), its scenario picked, the AV's goal star dragged and futures
//! predicted for it; a corrupt copy says what is wrong (file and byte offset) and the app stays
//! usable; a share link of the imported scene opened in a new session asks for the file and,
//! given it, restores the same query. Skips, and says so, without `../shared/data`.

mod support;

#[path = "../../data/tests/common/skip.rs"]
mod skip;

use fantoccini::{Client, Locator};
use serde_json::Value;
use std::time::Duration;
use support::{
    BrowserOptions, TempDir, drag, js, round_after, screenshot, star, start_browser, start_server_with_models, wait_for,
};

/// Opens `path` through the dataset file input (WebDriver types a file path into it).
async fn open_dataset(client: &Client, path: &std::path::Path) {
    let input = client.find(Locator::Id("dataset-file")).await.expect("the dataset file input");
    let path = path.canonicalize().expect("the file exists");
    input.send_keys(path.to_str().expect("a UTF-8 path")).await.expect("choose the file");
}

/// Drops `paths` on the scene list, as a user drags files onto the page: a `drop` event whose
/// `DataTransfer` holds the files (picked into a scratch file input, the one way WebDriver has
/// to hand the page a file).
async fn drop_files(client: &Client, paths: &[std::path::PathBuf]) {
    js(
        client,
        "let i = document.getElementById('drop-source');
         if (!i) { i = document.createElement('input'); i.type = 'file'; i.multiple = true; i.id = 'drop-source'; i.hidden = true; document.body.append(i); }
         return true;",
    )
    .await;
    let source = client.find(Locator::Id("drop-source")).await.expect("the drop's source input");
    let paths: Vec<String> =
        paths.iter().map(|p| p.canonicalize().expect("the file exists").to_str().expect("UTF-8").to_string()).collect();
    source.send_keys(&paths.join("\n")).await.expect("choose the files to drop");
    js(
        client,
        "const dt = new DataTransfer(); for (const f of document.getElementById('drop-source').files) dt.items.add(f);
         document.getElementById('scene-picker').dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
         return true;",
    )
    .await;
}

/// Waits until the listing of `name` has finished; gives its `data-scenarios` and the text of
/// its item (status and problems).
async fn listed(client: &Client, name: &str) -> (usize, String) {
    let script = format!(
        "const li = [...document.querySelectorAll('#imported-list li.imported-file')].find((l) => l.dataset.file === {name:?});
         return li && li.dataset.finished === 'true' ? [Number(li.dataset.scenarios), li.innerText] : null;"
    );
    wait_for(Duration::from_secs(60), "the file's listing", || async {
        let v = js(client, &script).await;
        let a = v.as_array()?;
        Some((a[0].as_u64()? as usize, a[1].as_str()?.to_string()))
    })
    .await
}

/// The AV's most likely future end in a round (the first model).
fn av_end(round: &Value) -> [f64; 2] {
    let av = round["models"][0]["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .find(|a| a["av"] == true)
        .expect("the AV's futures");
    let end = &av["best_end"];
    [end[0].as_f64().expect("x"), end[1].as_f64().expect("y")]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_womd_file_dropped_on_the_page_gives_its_scenario_and_futures_for_a_dragged_goal() {
    let Some(womd) = skip::shared_data("womd") else { return };
    let file = womd.join("motion_data_one_scenario.tfrecord");
    let server = start_server_with_models(&[]).await;
    let (_driver, client) = start_browser(BrowserOptions::default()).await;
    client.goto(&format!("{}/", server.url)).await.expect("open the app");
    let first = round_after(&client, 0, "the first prediction on a server scene").await;
    let importer_before: bool =
        js(&client, "return performance.getEntriesByType('resource').some((e) => e.name.includes('importer'));").await
            == Value::Bool(true);
    assert!(!importer_before, "the importer's module is not fetched before a dataset file is opened");

    // A corrupt copy first: the page names the file and the byte offset, and goes on.
    let tmp = TempDir::new("dataset-files");
    let mut bytes = std::fs::read(&file).expect("the WOMD file");
    let mut corrupt = bytes.clone();
    let last = corrupt.len() - 8;
    corrupt[last] ^= 0x40;
    let mut shard = corrupt.clone();
    shard.extend_from_slice(&bytes);
    let corrupt_path = tmp.0.join("corrupt.tfrecord");
    std::fs::write(&corrupt_path, &shard).expect("write the corrupt copy");
    open_dataset(&client, &corrupt_path).await;
    let (count, text) = listed(&client, "corrupt.tfrecord").await;
    assert_eq!(count, 1, "the sound record is listed: {text}");
    assert!(
        text.contains("corrupt.tfrecord at byte 0") && text.contains("CRC"),
        "the problem names file and offset: {text}"
    );
    // A cut-off file: the listing stops and says where.
    bytes.truncate(bytes.len() / 2);
    let cut_path = tmp.0.join("cut.tfrecord");
    std::fs::write(&cut_path, &bytes).expect("write the cut copy");
    open_dataset(&client, &cut_path).await;
    let (count, text) = listed(&client, "cut.tfrecord").await;
    assert_eq!(count, 0, "{text}");
    assert!(text.contains("stopped") && text.contains("cut.tfrecord at byte 0"), "{text}");

    // The real file, dropped on the page: its one scenario, picked, opens with futures.
    drop_files(&client, std::slice::from_ref(&file)).await;
    let (count, text) = listed(&client, "motion_data_one_scenario.tfrecord").await;
    assert_eq!(count, 1, "{text}");
    let scene_id = js(
        &client,
        "return [...document.querySelectorAll('#imported-list li.imported-file')].find((l) => l.dataset.file === 'motion_data_one_scenario.tfrecord').querySelector('li[data-scene-id]').dataset.sceneId;",
    )
    .await
    .as_str()
    .expect("the listed scene id")
    .to_string();
    js(
        &client,
        "[...document.querySelectorAll('#imported-list li.imported-file')].find((l) => l.dataset.file === 'motion_data_one_scenario.tfrecord').querySelector('li[data-scene-id]').click(); return true;",
    )
    .await;
    let opened = wait_for(Duration::from_secs(120), "a round of the imported scene", || async {
        let v =
            js(&client, "const p = document.getElementById('predictions'); return p ? p.dataset.summary : null;").await;
        let round: Value = serde_json::from_str(v.as_str()?).ok()?;
        (round["scene"] == scene_id.as_str()).then_some(round)
    })
    .await;
    let link = js(&client, "return location.hash;").await.as_str().unwrap_or_default().to_string();
    assert!(
        link.contains(&format!("scene={scene_id}")) && link.contains("file=motion_data_one_scenario.tfrecord"),
        "{link}"
    );

    // Drag the AV's goal: new futures, the AV's most likely one ending near the goal.
    let from = star(&client).await;
    let to = (from.0 + 40.0, from.1 - 30.0);
    drag(&client, from, to).await;
    let dragged = round_after(&client, opened["generation"].as_u64().unwrap(), "a round after the goal drag").await;
    assert_eq!(dragged["scene"], scene_id.as_str());
    let before = av_end(&opened);
    let after = av_end(&dragged);
    let moved = (after[0] - before[0]).hypot(after[1] - before[1]);
    assert!(moved > 1.0, "the AV's most likely future moved with its goal ({moved:.2} m)");
    screenshot(&client, "dataset-file-womd").await;
    let link = js(&client, "return location.href;").await.as_str().unwrap_or_default().to_string();
    assert!(link.contains("goal="), "{link}");
    assert!(generation(&first) > 0);
    client.close().await.expect("close");

    // The share link in a new session: the page asks for the file, then restores the query.
    let (_driver2, client) = start_browser(BrowserOptions::default()).await;
    client.goto(&link).await.expect("open the shared link");
    let prompt = wait_for(Duration::from_secs(60), "the request for the file", || async {
        let v =
            js(&client, "const e = document.getElementById('link-file-prompt'); return e ? e.innerText : null;").await;
        v.as_str().map(str::to_string)
    })
    .await;
    assert!(prompt.contains("motion_data_one_scenario.tfrecord") && prompt.contains(&scene_id), "{prompt}");
    open_dataset(&client, &file).await;
    let restored = wait_for(Duration::from_secs(120), "the shared query restored", || async {
        let v = js(
            &client,
            "const p = document.getElementById('predictions'); return p ? [p.dataset.summary, location.hash] : null;",
        )
        .await;
        let a = v.as_array()?;
        let round: Value = serde_json::from_str(a[0].as_str()?).ok()?;
        (round["scene"] == scene_id.as_str() && a[1].as_str()?.contains("goal=")).then_some(round)
    })
    .await;
    let again = av_end(&restored);
    assert!((again[0] - after[0]).hypot(again[1] - after[1]) < 1e-3, "the same futures: {again:?} vs {after:?}");
    let prompt_left = js(&client, "return document.getElementById('link-file-prompt') !== null;").await;
    assert_eq!(prompt_left, Value::Bool(false), "the request for the file is gone");
}

fn generation(round: &Value) -> u64 {
    round["generation"].as_u64().unwrap_or(0)
}

/// Opens several files at once through the dataset file input.
async fn open_datasets(client: &Client, paths: &[std::path::PathBuf]) {
    let input = client.find(Locator::Id("dataset-file")).await.expect("the dataset file input");
    let paths: Vec<String> =
        paths.iter().map(|p| p.canonicalize().expect("the file exists").to_str().expect("UTF-8").to_string()).collect();
    input.send_keys(&paths.join("\n")).await.expect("choose the files");
}

/// Picks the first scene listed under `name` and waits for a round of it; gives its id.
async fn pick_first(client: &Client, name: &str) -> String {
    let script = format!(
        "const li = [...document.querySelectorAll('#imported-list li.imported-file')].find((l) => l.dataset.file === {name:?});
         const e = li.querySelector('li[data-scene-id]'); e.click(); return e.dataset.sceneId;"
    );
    let scene_id = js(client, &script).await.as_str().expect("a listed scene").to_string();
    wait_for(Duration::from_secs(120), "a round of the picked scene", || async {
        let v =
            js(client, "const p = document.getElementById('predictions'); return p ? p.dataset.summary : null;").await;
        let round: Value = serde_json::from_str(v.as_str()?).ok()?;
        (round["scene"] == scene_id.as_str() && !round["models"][0]["agents"].as_array()?.is_empty()).then_some(())
    })
    .await;
    scene_id
}

/// An INTERACTION recording and an Argoverse 2 scenario, each opened with its map, list their
/// scenes (every window of the recording; the one scenario), which
/// open with futures; a CSV opened without its map is refused with the reason.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn interaction_and_argoverse_files_opened_with_their_maps_give_their_scenes() {
    let (Some(interaction), Some(av2)) = (skip::shared_data("interaction"), skip::shared_data("av2")) else { return };
    let location = "DR_USA_Intersection_EP0";
    let csv = interaction.join("tracks").join(location).join("vehicle_tracks_000.csv");
    let osm = interaction.join("maps").join(format!("{location}.osm"));
    let id = "0a1e6f0a-1817-4a98-b02e-db8c9327d151";
    let parquet = av2.join(id).join(format!("scenario_{id}.parquet"));
    let archive = av2.join(id).join(format!("log_map_archive_{id}.json"));
    let server = start_server_with_models(&[]).await;
    let (_driver, client) = start_browser(BrowserOptions::default()).await;
    client.goto(&format!("{}/", server.url)).await.expect("open the app");
    round_after(&client, 0, "the first prediction on a server scene").await;

    open_datasets(&client, std::slice::from_ref(&csv)).await;
    let refused = wait_for(Duration::from_secs(30), "the refusal", || async {
        js(&client, "const e = document.getElementById('import-error'); return e ? e.innerText : null;")
            .await
            .as_str()
            .map(str::to_string)
    })
    .await;
    assert!(refused.contains("vehicle_tracks_000.csv") && refused.contains(".osm"), "{refused}");

    open_datasets(&client, &[csv.clone(), osm]).await;
    let (windows, text) = listed(&client, "vehicle_tracks_000.csv").await;
    assert!(windows > 10, "every window of the recording: {text}");
    assert!(text.contains("INTERACTION train window from frame"), "{text}");
    let scene_id = pick_first(&client, "vehicle_tracks_000.csv").await;
    assert!(scene_id.starts_with(location), "{scene_id}");

    open_datasets(&client, &[parquet, archive]).await;
    let (scenarios, text) = listed(&client, &format!("scenario_{id}.parquet")).await;
    assert_eq!(scenarios, 1, "{text}");
    let scene_id = pick_first(&client, &format!("scenario_{id}.parquet")).await;
    assert!(scene_id.contains(id), "{scene_id}");
    screenshot(&client, "dataset-file-av2").await;
}
