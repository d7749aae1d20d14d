//! # teleop-bridge — the loop's channels on a network, in types ROS 2 tools read
//!
//! The loop is one machine by nature (shared memory, hard deadlines); the people and
//! programs around it are not. `teleop-bridge` is a process of its own that forwards the
//! loop's iceoryx2 channels (run prefix `--prefix`) to and from [Zenoh](https://zenoh.io):
//!
//! - **out** (always, unless the channel is inbound): the state, the command, the intent
//!   and the simulator's ground truth, each twice — as the loop's own bytes for another
//!   bridge ([`native`]) and as messages any tool reads ([`ros`]):
//!   `sensor_msgs/msg/JointState`, `geometry_msgs/msg/WrenchStamped`,
//!   `geometry_msgs/msg/PoseStamped` in CDR, the intent and the truth as JSON with the task
//!   states' names. The truth channel is optional (a real driver has none): a loop without
//!   it costs nothing, the bridge only keeps looking for it;
//! - **in** (only when asked, `--inbound intent|state|truth`): another bridge's native
//!   samples, published into the loop's channel (this bridge is then that channel's one
//!   publisher). The truth comes in only beside the state (on a host without a plant, so
//!   that a remote recogniser's host can score itself). A command from the network drives
//!   the motors: `--inbound command` needs `--allow-commands`, and such commands meet the
//!   plant's checks like any other.
//!
//! Off the tick path by construction: it attaches to the outbound channels as a read-only
//! subscriber ([`shm_types::services::Reader::attach`]: safe overflow, so a slow bridge
//! loses its own oldest samples and never slows the loop), listens to no wake-up (the
//! plant's notify after a state wakes nobody more), and drains every `--poll-us`
//! (250 µs) on its own clock. Zenoh puts use congestion control *drop*: a slow network
//! loses samples, it never blocks the bridge.
//!
//! ## Keys
//!
//! Under the namespace `teleop/<prefix>` (`--namespace` to change it): `joint_states`,
//! `wrench`, `tool_pose`, `joint_commands`, `intent`, `truth` ([`ros`]) and
//! `teleop/v<contract>/{state,command,intent,truth}` ([`native`]). The key of a ROS 2 topic is
//! its name without the leading `/`, as the Zenoh–ROS 2 DDS bridge
//! (`zenoh-bridge-ros2dds`) maps topics: with that bridge on the ROS 2 side, connected
//! to this one, `/teleop/cell1/joint_states` is an ordinary topic. rmw_zenoh's keys
//! (`<domain>/<topic>/<type>/<type hash>` plus an attachment on every sample) are not
//! matched: they tie the key to a ROS distribution's type hashes, and ros2dds needs no
//! ROS-specific key at all. A ROS 2 name allows `A–Z a–z 0–9 _` only: give a run whose
//! prefix has `-` a `--namespace` such as `teleop/cell1`.
//!
//! ## Liveness
//!
//! Each bridge holds a Zenoh liveliness token `<ns>/bridges/<zenoh id>` and says when
//! another bridge's token comes and goes (a closed connection drops it at once; a
//! silent peer after the 1 s lease). An inbound channel that falls silent for
//! `--quiet-ms` (50 ms) after flowing is said as a lost link and counted; the flow's
//! return is said too. Connect endpoints are retried every 100–500 ms for ever, so a
//! restarted peer is found again without help.
//!
//! ```
//! use teleop_bridge::{cdr::CdrWriter, ros};
//! use shm_types::messages::PlantStateMsg;
//! let mut w = CdrWriter::default();
//! let state = PlantStateMsg { time: 1.5, ..Default::default() };
//! let bytes = ros::wrench_stamped(&mut w, &state);
//! assert_eq!(&bytes[..4], &[0, 1, 0, 0]); // CDR little endian
//! // header, stamp, "base" (length, 4 bytes, NUL), padding to 8, six float64
//! assert_eq!(bytes.len(), 4 + 8 + 9 + 7 + 48);
//! ```

#![warn(missing_docs)]

pub mod bridge;
pub mod cdr;
pub mod harness;
pub mod native;
pub mod net;
pub mod ros;

pub use bridge::{run, BridgeError, Channel, Counters, Options};
