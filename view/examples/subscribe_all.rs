//! A Foxglove WebSocket client that subscribes to every channel a server advertises and
//! counts the messages it gets per topic: the load of a connected Foxglove app on the view,
//! for measuring the loop with and without a client (docs/RECORDING.md, "Live view").
//!
//! `cargo run --release -p teleop-view --example subscribe_all -- ws://127.0.0.1:8765 [SECONDS]`
//!
//! It connects as soon as the server accepts (retrying for 60 s) and stops after SECONDS
//! (default 30) or when the server closes.

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

fn main() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let url = args
        .next()
        .ok_or("usage: subscribe_all ws://HOST:PORT [SECONDS]")?;
    let seconds: f64 = match args.next() {
        Some(s) => s.parse().map_err(|e| format!("SECONDS {s:?}: {e}"))?,
        None => 30.0,
    };
    let host = url.trim_start_matches("ws://").to_string();
    let since = Instant::now();
    let stream = loop {
        match TcpStream::connect(&host) {
            Ok(s) => break s,
            Err(_) if since.elapsed() < Duration::from_secs(60) => {
                std::thread::sleep(Duration::from_millis(100))
            }
            Err(e) => return Err(format!("{url}: {e}")),
        }
    };
    stream
        .set_read_timeout(Some(Duration::from_millis(200)))
        .map_err(|e| e.to_string())?;
    let mut request = url
        .as_str()
        .into_client_request()
        .map_err(|e| e.to_string())?;
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.sdk.v1".parse().map_err(|_| "header")?,
    );
    let (mut ws, _) =
        tungstenite::client(request, stream).map_err(|e| format!("handshake: {e}"))?;
    let mut topics: BTreeMap<u32, String> = BTreeMap::new();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut bytes = 0u64;
    let started = Instant::now();
    while started.elapsed().as_secs_f64() < seconds {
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
            Err(_) => break,
        };
        match msg {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).map_err(|e| e.to_string())?;
                if v["op"] == "advertise" {
                    let mut subs = Vec::new();
                    for c in v["channels"].as_array().into_iter().flatten() {
                        let id = topics.len() as u32 + 1;
                        topics.insert(id, c["topic"].as_str().unwrap_or("?").to_string());
                        subs.push(serde_json::json!({"id": id, "channelId": c["id"]}));
                    }
                    let m = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                    ws.send(Message::Text(m.to_string().into()))
                        .map_err(|e| e.to_string())?;
                }
            }
            Message::Binary(b) if b.len() >= 13 && b[0] == 1 => {
                bytes += b.len() as u64;
                let sub = u32::from_le_bytes([b[1], b[2], b[3], b[4]]);
                let topic = topics.get(&sub).cloned().unwrap_or_else(|| "?".into());
                *counts.entry(topic).or_default() += 1;
            }
            _ => {}
        }
    }
    let _ = ws.close(None);
    let secs = started.elapsed().as_secs_f64();
    for (topic, n) in &counts {
        println!("{topic:20} {n:8} messages  {:8.1} /s", *n as f64 / secs);
    }
    println!("{:.1} MB in {secs:.1} s", bytes as f64 / 1e6);
    Ok(())
}
