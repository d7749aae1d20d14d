//! The live view against a real loop: `controller demo --clock realtime --view
//! 127.0.0.1:0` runs the three processes over real iceoryx2 channels on their own run
//! prefix with `teleop-view` beside them; a WebSocket client here speaks the Foxglove
//! protocol to it (subprotocol `foxglove.sdk.v1`, serverInfo, advertise, subscribe, binary message frames)
//! and decodes a message of every channel. And: an address in use or not this machine's
//! is one line and exit status 1, from `teleop-view` and from the demo before its loop.

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use teleop_harness::{Output, Process, Stream};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

const VIEW: &str = env!("CARGO_BIN_EXE_teleop-view");

/// The target dir's binaries (`controller`, `plant-sim`, `recognizer` built when missing).
fn bin_dir() -> PathBuf {
    let dir = Path::new(VIEW).parent().unwrap().to_path_buf();
    let packages = ["controller", "plant-sim", "recognizer"];
    if packages
        .iter()
        .any(|n| teleop_harness::sibling(&dir, n).is_err())
    {
        teleop_harness::cargo_build(&dir, &packages, false).unwrap();
    }
    dir
}

fn out_dir(name: &str) -> PathBuf {
    let d = bin_dir()
        .join("view-tests")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A light planar model (the paper preset, composed task input): seconds to train.
fn train_model(dir: &Path) -> PathBuf {
    let bins = bin_dir();
    let train = dir.join("train.csv");
    let model = dir.join("model.json");
    assert!(Command::new(bins.join("plant-sim"))
        .args(["synth", "--task", "planar", "--runs", "3", "--seed", "1", "--out"])
        .arg(&train)
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success());
    assert!(Command::new(bins.join("recognizer"))
        .args(["train", "--data"])
        .arg(&train)
        .arg("--out")
        .arg(&model)
        .args([
            "--preset",
            "paper",
            "--task-input",
            "composed",
            "--select",
            "off",
        ])
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success());
    model
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

/// A WebSocket handshake offering `subprotocols`; the response, and the socket if accepted.
fn handshake(url: &str, subprotocols: &str) -> Result<(WebSocket<TcpStream>, Option<String>), u16> {
    let mut request = url.into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", subprotocols.parse().unwrap());
    let stream = TcpStream::connect(url.trim_start_matches("ws://")).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    match tungstenite::client(request, stream) {
        Ok((socket, response)) => {
            let negotiated = response
                .headers()
                .get("Sec-WebSocket-Protocol")
                .and_then(|v| v.to_str().ok())
                .map(String::from);
            Ok((socket, negotiated))
        }
        Err(tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r))) => {
            Err(r.status().as_u16())
        }
        Err(e) => panic!("handshake with {url}: {e}"),
    }
}

/// The Foxglove app's offer: the protocol's old name and the SDK's name for the same v1
/// protocol (inline schemas in `advertise`). The SDK's server speaks only its own names
/// (`foxglove.sdk.v1`, `foxglove.sdk.v1.1`) and picks `foxglove.sdk.v1` here.
fn connect(url: &str) -> WebSocket<TcpStream> {
    let (socket, negotiated) = handshake(url, "foxglove.websocket.v1, foxglove.sdk.v1")
        .unwrap_or_else(|status| panic!("handshake refused: HTTP {status}"));
    assert_eq!(negotiated.as_deref(), Some("foxglove.sdk.v1"));
    socket
}

#[test]
fn a_foxglove_client_gets_every_channel_of_a_running_loop() {
    let out = out_dir("live");
    let model = train_model(&out);
    let dir = bin_dir();
    let mut demo = Command::new(dir.join("controller"));
    demo.args([
        "demo",
        "--clock",
        "realtime",
        "--duration",
        "12",
        "--view",
        "127.0.0.1:0",
        "--json",
        "--no-build",
        "--no-rt",
        "--no-plots",
        "--no-record",
    ])
    .arg("--model")
    .arg(&model)
    .arg("--bin-dir")
    .arg(&dir)
    .arg("--out")
    .arg(&out);
    // Killed and reaped however the test leaves; its stderr (status lines each second)
    // kept, the live view's URL read from it.
    let mut demo = Process::spawn("controller demo", demo, Output::Null, Output::Lines).unwrap();
    let line = demo
        .wait_for_line(Stream::Stderr, "ws://", Duration::from_secs(60))
        .expect("the demo prints the live view's address");
    let at = line.find("ws://").unwrap();
    let url: String = line[at..].split([' ', ')']).next().unwrap().to_string();
    assert!(
        url.starts_with("ws://127.0.0.1:") && !url.ends_with(":0"),
        "{url}"
    );

    // A client that offers only the protocol's old name is refused (HTTP 400): the SDK
    // renamed the subprotocol (its v1 is the same protocol).
    assert_eq!(
        handshake(&url, "foxglove.websocket.v1").err(),
        Some(400),
        "the SDK's server negotiates only foxglove.sdk.v1 / v1.1"
    );
    let mut ws = connect(&url);
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut server_info: Option<Value> = None;
    // channel id → (topic, schema name, encoding)
    let mut channels: BTreeMap<u64, (String, String, String)> = BTreeMap::new();
    let mut subscribed: BTreeMap<u32, String> = BTreeMap::new();
    let mut first: BTreeMap<String, (u64, Value)> = BTreeMap::new();
    let expected: BTreeSet<&str> = [
        "/tf",
        "/tool_pose",
        "/scene",
        "/teleop/state",
        "/teleop/command",
        "/teleop/intent",
        "/teleop/estimate",
        "/log",
        "/view/status",
    ]
    .into();
    let mut scene_ids: BTreeSet<String> = BTreeSet::new();
    while Instant::now() < deadline {
        let msg = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            // The view leaves after the run: what came until then is checked below.
            Err(e) => {
                eprintln!("the view closed the connection: {e}");
                break;
            }
        };
        match msg {
            Message::Text(text) => {
                let v: Value = serde_json::from_str(&text).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => server_info = Some(v),
                    Some("advertise") => {
                        let mut subs = Vec::new();
                        for c in v["channels"].as_array().unwrap() {
                            let id = c["id"].as_u64().unwrap();
                            let topic = c["topic"].as_str().unwrap().to_string();
                            assert_eq!(c["schemaEncoding"], "jsonschema", "{c}");
                            let schema: Value =
                                serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
                            assert!(schema["required"].is_array(), "{topic}: required");
                            channels.insert(
                                id,
                                (
                                    topic.clone(),
                                    c["schemaName"].as_str().unwrap().to_string(),
                                    c["encoding"].as_str().unwrap().to_string(),
                                ),
                            );
                            let sub_id = 100 + subscribed.len() as u32;
                            subscribed.insert(sub_id, topic);
                            subs.push(serde_json::json!({"id": sub_id, "channelId": id}));
                        }
                        let subscribe =
                            serde_json::json!({"op": "subscribe", "subscriptions": subs});
                        ws.send(Message::Text(subscribe.to_string().into()))
                            .unwrap();
                    }
                    _ => {}
                }
            }
            Message::Binary(bytes) => {
                assert_eq!(bytes[0], 1, "opcode 1: a message data frame");
                let sub = u32::from_le_bytes(bytes[1..5].try_into().unwrap());
                let log_time = u64::from_le_bytes(bytes[5..13].try_into().unwrap());
                let topic = subscribed
                    .get(&sub)
                    .unwrap_or_else(|| panic!("message for unknown subscription {sub}"))
                    .clone();
                let payload: Value = serde_json::from_slice(&bytes[13..])
                    .unwrap_or_else(|e| panic!("{topic}: payload is not JSON: {e}"));
                if topic == "/scene" {
                    for e in payload["entities"].as_array().unwrap() {
                        scene_ids.insert(e["id"].as_str().unwrap().to_string());
                    }
                }
                first.entry(topic).or_insert((log_time, payload));
            }
            _ => {}
        }
        let all_seen = expected.iter().all(|t| first.contains_key(*t));
        if all_seen
            && ["reference", "force", "fixture"]
                .iter()
                .all(|i| scene_ids.contains(*i))
        {
            break;
        }
    }
    let _ = ws.close(None);

    let info = server_info.expect("serverInfo received");
    assert!(
        info["name"]
            .as_str()
            .unwrap()
            .starts_with("teleop-view demo"),
        "{info}"
    );
    let topics: BTreeSet<&str> = channels.values().map(|c| c.0.as_str()).collect();
    assert_eq!(topics, expected, "advertised channels");
    let schema = |topic: &str| {
        channels
            .values()
            .find(|c| c.0 == topic)
            .map(|c| (c.1.as_str(), c.2.as_str()))
            .unwrap()
    };
    assert_eq!(schema("/tf"), ("foxglove.FrameTransforms", "json"));
    assert_eq!(schema("/tool_pose"), ("foxglove.PoseInFrame", "json"));
    assert_eq!(schema("/scene"), ("foxglove.SceneUpdate", "json"));
    assert_eq!(schema("/log"), ("foxglove.Log", "json"));
    assert_eq!(schema("/teleop/intent"), ("teleop.Intent.v3", "json"));
    let missing: Vec<_> = expected
        .iter()
        .filter(|t| !first.contains_key(**t))
        .collect();
    assert!(missing.is_empty(), "no message on {missing:?}");
    for i in ["reference", "force", "fixture"] {
        assert!(
            scene_ids.contains(i),
            "no {i} entity in /scene: {scene_ids:?}"
        );
    }
    // Log times on the wall clock (ns since the epoch), within a minute of now.
    for (topic, (log_time, _)) in &first {
        let age = now_ns().abs_diff(*log_time);
        assert!(
            age < 60_000_000_000,
            "{topic}: log time {log_time} is not now"
        );
    }
    let tf = &first["/tf"].1;
    let children: Vec<&str> = tf["transforms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["child_frame_id"].as_str().unwrap())
        .collect();
    assert_eq!(
        children,
        ["link1", "link2", "link3", "link4", "link5", "link6", "sensor", "tool"]
    );
    let estimate = &first["/teleop/estimate"].1;
    let probabilities = estimate["probabilities"].as_object().unwrap();
    let names: Vec<&String> = probabilities.keys().collect();
    assert_eq!(names.len(), 6, "{estimate}");
    assert!(probabilities.contains_key("S1"), "named states: {estimate}");
    assert!(estimate["cusum_statistic"].is_number(), "{estimate}");
    assert!(first["/teleop/command"].1["fixture_weight"].is_number());
    assert!(first["/log"].1["message"].is_string() && first["/log"].1["level"].is_u64());
    assert!(first["/view/status"].1["received"]["state"].is_u64());

    // The loop ran to its end undisturbed and the view left after it.
    let status = demo.wait_for(Duration::from_secs(90)).unwrap();
    let text = demo.text(Stream::Stderr);
    assert!(status.success(), "the demo failed:\n{text}");
    let log = std::fs::read_to_string(out.join("view.log")).unwrap();
    assert!(log.contains("received state"), "{log}");
    let prefix = text
        .split("run prefix ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .expect("the realtime demo says its run prefix")
        .to_string();
    assert_eq!(info["name"], format!("teleop-view {prefix}"));
    assert!(
        !shm_types::services::running_channels()
            .unwrap()
            .iter()
            .any(|c| c.run == prefix),
        "the run's channels are gone"
    );
}

#[test]
fn an_address_in_use_or_not_this_machines_is_one_line_and_exit_1() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    for (listen, why) in [
        (addr.as_str(), "in use"),
        ("192.0.2.1:8765", "assign requested address"),
    ] {
        let started = Instant::now();
        let out = Command::new(VIEW)
            .args(["--prefix", "no-such-run", "--listen", listen])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{listen}: {err}");
        assert_eq!(err.lines().count(), 1, "one line: {err}");
        assert!(err.contains(listen) && err.contains(why), "{err}");
        assert!(out.stdout.is_empty(), "never said it listens");
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "before waiting for a loop"
        );
    }

    // The demo: one line, non-zero, before its loop starts (no plant log).
    let out = out_dir("in-use");
    let dir = bin_dir();
    let run = Command::new(dir.join("controller"))
        .args([
            "demo",
            "--no-build",
            "--no-rt",
            "--duration",
            "1",
            "--view",
            &addr,
        ])
        .arg("--model")
        .arg(out.join("never-read.json"))
        .arg("--bin-dir")
        .arg(&dir)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("--view") && err.contains("in use"), "{err}");
    assert!(!out.join("plant.log").exists(), "the loop never started");
    drop(taken);
}
