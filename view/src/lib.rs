//! # teleop-view — the running loop, live, in Foxglove
//!
//! `teleop-view --prefix RUN [--listen 127.0.0.1:8765]` attaches to a running loop and
//! serves it over the Foxglove WebSocket protocol, with the official `foxglove` SDK's server
//! (0.30, only its `live_visualization` feature: no TLS, no remote access, no derive). In
//! Foxglove: *Open connection → Foxglove WebSocket → `ws://127.0.0.1:8765`*, then the
//! shipped layout `assets/foxglove/teleop-layout.json`. `controller demo --view [ADDR]`
//! starts it beside the loop.
//!
//! The SDK's server negotiates the subprotocols `foxglove.sdk.v1` (the protocol formerly
//! named `foxglove.websocket.v1`, unchanged: inline schemas in `advertise`) and
//! `foxglove.sdk.v1.1` (a schema table); the Foxglove app offers them. A client that
//! offers only the old name `foxglove.websocket.v1` (older Lichtblick, ws-protocol's
//! TypeScript client) is refused with HTTP 400 by the SDK's handshake.
//!
//! | topic | schema | what | rate |
//! |---|---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | the arm along its DH chain, `base` → `link1` … `link6` → `sensor` → `tool` | `--scene-hz` (60) of wall-clock time |
//! | `/tool_pose` | `foxglove.PoseInFrame` | the tool pose in `base` | `--scene-hz` |
//! | `/scene` | `foxglove.SceneUpdate` | `reference` path, active `fixture` primitive (opacity = its probability), measured `force` arrow | `--scene-hz`; fixture ≤ 20 Hz on a change |
//! | `/teleop/state`, `/teleop/command`, `/teleop/intent` | the recording's (`teleop.*.v3`) | every message of the loop's channels, as a recording has them (the intent with its state's and gesteme's names; `fixture_weight` in the command) | full rate |
//! | `/teleop/estimate` | `teleop.Estimate` | each task state's probability by name (`S1` … `S6`), the CUSUM statistic and alarm | every intent |
//! | `/log` | `foxglove.Log` | the loop's warnings as the channels show them ([`events`]): watchdog halt, emergency stop, controller halt, stale intents, budget overruns, lost states, the recognised state, the end of the run | on a change |
//! | `/view/status` | `teleop.ViewStatus` | the view's own counts: clients, messages received and lost per channel, 3D frames sent | 1 Hz |
//!
//! The 3D topics are built by the recording's own code ([`teleop_record::foxglove::Scene`]),
//! the loop's topics by the recording's encoders: a recording and the live view show the
//! same messages.
//!
//! ## Never in the loop's way
//!
//! The view is its own process, at the lowest scheduling priority (`SCHED_IDLE`: it gets
//! only the CPU time the loop leaves). It attaches to the loop's channels read-only
//! ([`shm_types::services::Reader::attach`]: never a publisher, never creating a channel),
//! and the channels' safe overflow means a view that cannot keep up loses its own oldest
//! samples — counted from the sequence gaps, said in `/log` and `/view/status` and in the
//! status line it prints each second — and never slows the loop. It serialises a topic only
//! while a client subscribes to it. Between the view and a slow client the SDK's per-client
//! queue (1024 messages) drops the oldest (not counted by the SDK's API).
//!
//! ## Start-up
//!
//! The server binds first and prints one line on stdout, `teleop-view: listening on
//! ws://HOST:PORT` (port 0 picks a free port; the line says which); an address in use or not
//! this machine's is one line on stderr and exit status 1 before it waits for the loop. It
//! then waits up to `--wait` seconds for the run's channels, serves until the run's last
//! state (+ `--linger`) or a signal.

#![warn(missing_docs)]

pub mod events;
mod live;

pub use live::{
    parse_listen, LiveView, ViewConfig, ViewError, TOPIC_ESTIMATE, TOPIC_LOG, TOPIC_STATUS,
};
