//! The contract as data: every message's size, alignment, iceoryx2 type name and every
//! field's offset, size and element type, read from the Rust types themselves, and the
//! contract's constants (flag bits, modes, limits).
//!
//! The bindings for drivers written in other languages are **generated** from these
//! tables ([`c_header`], [`python_module`], and the layout tables of docs/DRIVER.md,
//! [`markdown_tables`]), and a test of this crate (`tests/bindings.rs`) fails when the
//! checked-in files differ from what the current Rust layout generates. Regenerate them
//! after changing a message with
//!
//! ```text
//! UPDATE_BINDINGS=1 cargo test --release -p shm-types --test bindings
//! ```
//!
//! The tables cannot drift from the structs: [`messages`] names every field of each
//! message in an exhaustive pattern (a field added to a struct and not to its table does
//! not compile), takes each offset from `offset_of!` and each element type and count from
//! the field's Rust type.
//!
//! ```
//! use shm_types::layout;
//! let state = &layout::messages()[0];
//! assert_eq!(state.name, "PlantStateMsg");
//! let first = &state.fields[0];
//! assert_eq!((first.name, first.offset, first.scalar.rust()), ("sequence", 0, "u64"));
//! ```

use crate::messages::{
    command_mode, joint_status, state_flags, truth_phase, CommandMsg, GroundTruthMsg, IntentMsg,
    PlantStateMsg, CONTRACT_VERSION,
};
use core::fmt::Write;
use core::mem::{align_of, offset_of, size_of};
use iceoryx2::prelude::ZeroCopySend;

/// The element types the messages are made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    /// `u8`
    U8,
    /// `i16`
    I16,
    /// `i32`
    I32,
    /// `u32`
    U32,
    /// `u64`
    U64,
    /// `f64` (IEEE-754 binary64)
    F64,
}

impl Scalar {
    /// The Rust name.
    pub fn rust(self) -> &'static str {
        match self {
            Scalar::U8 => "u8",
            Scalar::I16 => "i16",
            Scalar::I32 => "i32",
            Scalar::U32 => "u32",
            Scalar::U64 => "u64",
            Scalar::F64 => "f64",
        }
    }
    /// The C name (`<stdint.h>`).
    pub fn c(self) -> &'static str {
        match self {
            Scalar::U8 => "uint8_t",
            Scalar::I16 => "int16_t",
            Scalar::I32 => "int32_t",
            Scalar::U32 => "uint32_t",
            Scalar::U64 => "uint64_t",
            Scalar::F64 => "double",
        }
    }
    /// The Python `ctypes` name.
    pub fn ctypes(self) -> &'static str {
        match self {
            Scalar::U8 => "ctypes.c_uint8",
            Scalar::I16 => "ctypes.c_int16",
            Scalar::I32 => "ctypes.c_int32",
            Scalar::U32 => "ctypes.c_uint32",
            Scalar::U64 => "ctypes.c_uint64",
            Scalar::F64 => "ctypes.c_double",
        }
    }
    /// Size in bytes (also its alignment on the platforms iceoryx2 supports).
    pub fn size(self) -> usize {
        match self {
            Scalar::U8 => 1,
            Scalar::I16 => 2,
            Scalar::I32 | Scalar::U32 => 4,
            Scalar::U64 | Scalar::F64 => 8,
        }
    }
}

/// A type a message field can have: a scalar or a fixed-size array of one.
pub trait FieldType {
    /// The element type.
    const SCALAR: Scalar;
    /// Elements (1 for a scalar).
    const COUNT: usize;
    /// Whether the field is an array (also an array of one).
    const ARRAY: bool;
}

macro_rules! scalar_field {
    ($($t:ty => $s:ident),*) => {$(
        impl FieldType for $t {
            const SCALAR: Scalar = Scalar::$s;
            const COUNT: usize = 1;
            const ARRAY: bool = false;
        }
    )*};
}
scalar_field!(u8 => U8, i16 => I16, i32 => I32, u32 => U32, u64 => U64, f64 => F64);

impl<T: FieldType, const N: usize> FieldType for [T; N] {
    const SCALAR: Scalar = T::SCALAR;
    const COUNT: usize = N * T::COUNT;
    const ARRAY: bool = true;
}

/// One field of a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// The field's name (the same in Rust, C and Python).
    pub name: &'static str,
    /// Offset from the start of the message, bytes.
    pub offset: usize,
    /// Size, bytes.
    pub size: usize,
    /// Element type.
    pub scalar: Scalar,
    /// Elements (1 for a scalar).
    pub count: usize,
    /// Whether it is an array.
    pub array: bool,
}

impl Field {
    /// The type as Rust writes it: `u64`, `[f64; 6]`.
    pub fn rust_type(&self) -> String {
        if self.array {
            format!("[{}; {}]", self.scalar.rust(), self.count)
        } else {
            self.scalar.rust().to_string()
        }
    }
}

/// One message of the contract.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageLayout {
    /// The Rust struct's name, also the C and Python name.
    pub name: &'static str,
    /// The iceoryx2 type name (carries the contract version).
    pub type_name: &'static str,
    /// The channel it travels on (`teleop/<run>/<channel>`).
    pub channel: &'static str,
    /// Why a driver may leave this channel out (`None`: the loop needs it).
    pub optional: Option<&'static str>,
    /// Size, bytes.
    pub size: usize,
    /// Alignment, bytes.
    pub align: usize,
    /// The fields in memory order (C layout: declaration order).
    pub fields: Vec<Field>,
}

fn field_type<M, F: FieldType>(_read: impl FnOnce(M) -> F) -> (Scalar, usize, bool) {
    (F::SCALAR, F::COUNT, F::ARRAY)
}

macro_rules! layout {
    ($t:ident on $channel:literal { $($f:ident),* $(,)? }) => {
        layout!(@ $t, $channel, None, { $($f),* })
    };
    ($t:ident on $channel:literal, optional $optional:expr, { $($f:ident),* $(,)? }) => {
        layout!(@ $t, $channel, $optional, { $($f),* })
    };
    (@ $t:ident, $channel:literal, $optional:expr, { $($f:ident),* }) => {{
        // Exhaustive: a field added to the struct and not listed here does not compile.
        #[allow(dead_code)]
        fn every_field_listed(m: $t) {
            let $t { $($f: _),* } = m;
        }
        MessageLayout {
            name: stringify!($t),
            // SAFETY: type_name only returns the derive's string literal.
            type_name: unsafe { <$t as ZeroCopySend>::type_name() },
            channel: $channel,
            optional: $optional,
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$({
                let (scalar, count, array) = field_type(|m: $t| m.$f);
                Field {
                    name: stringify!($f),
                    offset: offset_of!($t, $f),
                    size: scalar.size() * count,
                    scalar,
                    count,
                    array,
                }
            }),*],
        }
    }};
}

/// What docs/DRIVER.md and the bindings say of the truth channel.
const TRUTH_IS_OPTIONAL: &str = "published by plant-sim only; a real driver need not \
publish it and nothing in the loop reads it (tools score the loop with it)";

/// The four messages, in the order state, command, intent, and the optional truth.
pub fn messages() -> [MessageLayout; 4] {
    [
        layout!(PlantStateMsg on "state" {
            sequence, publish_ns, time, period, joint_positions, joint_velocities,
            applied_commands, wrench_sensor, wrench_tool_base, tool_position,
            tool_orientation, sensor_age, joint_status, sensor_status, flags, raw_counts,
            filter_id, _pad, rejected_commands, session, arm_id,
        }),
        layout!(CommandMsg on "command" {
            sequence, time, receive_ns, send_ns, joint_velocities, mode, reasons,
            intent_sequence, fixture_weight, refused_intents, budget_overruns,
        }),
        layout!(IntentMsg on "intent" {
            sequence, time, send_ns, compute_ns, state_probs, gesteme_probs, confidence,
            symbols, superseded_states, state_count, gesteme_count, most_probable, gesteme,
            cusum_alarm, deadline_met, log_likelihood, cusum_statistic, evidence_sequence,
            evidence_age, budget_overruns, lost_states, deferred_symbols, previous_work_ns,
        }),
        layout!(GroundTruthMsg on "truth", optional Some(TRUTH_IS_OPTIONAL), {
            sequence, session, time, hand_force, intent_point, true_wrench, contact_force,
            clearance, contact_ticks, contact_events, sub_task, gesteme, script_entry, phase,
            contacts, _pad,
        }),
    ]
}

/// A named group of constants of the contract.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConstantGroup {
    /// The group (the Rust module, or `contract`).
    pub name: &'static str,
    /// What the values are.
    pub doc: &'static str,
    /// Name and value.
    pub values: Vec<(&'static str, u64)>,
}

/// The contract's constants: the version, the sizes, the bit and mode values.
pub fn constants() -> Vec<ConstantGroup> {
    vec![
        ConstantGroup {
            name: "contract",
            doc: "version, array sizes, channel settings and the watchdog",
            values: vec![
                ("CONTRACT_VERSION", u64::from(CONTRACT_VERSION)),
                ("JOINTS", crate::arm::JOINTS as u64),
                ("MAX_TASK_STATES", crate::task::MAX_TASK_STATES as u64),
                ("MAX_GESTEMES", crate::task::MAX_GESTEMES as u64),
                ("MAX_PUBLISHERS", 1),
                ("MAX_SUBSCRIBERS", crate::services::MAX_SUBSCRIBERS as u64),
                (
                    "SUBSCRIBER_BUFFER",
                    crate::services::SUBSCRIBER_BUFFER as u64,
                ),
                ("HISTORY_SIZE", 0),
                ("MAX_NOTIFIERS", crate::services::MAX_SUBSCRIBERS as u64),
                ("MAX_LISTENERS", crate::services::MAX_SUBSCRIBERS as u64),
                ("WATCHDOG_TICKS", crate::messages::WATCHDOG_TICKS),
                ("INTENT_SEQUENCE_NONE", u64::MAX),
            ],
        },
        ConstantGroup {
            name: "joint_status",
            doc: "bits of PlantStateMsg.joint_status (per module)",
            values: vec![
                ("HALTED", u64::from(joint_status::HALTED)),
                ("MOTION", u64::from(joint_status::MOTION)),
                ("BEYOND_LIMIT", u64::from(joint_status::BEYOND_LIMIT)),
                ("ERROR", u64::from(joint_status::ERROR)),
            ],
        },
        ConstantGroup {
            name: "state_flags",
            doc: "bits of PlantStateMsg.flags",
            values: vec![
                ("END_OF_RUN", u64::from(state_flags::END_OF_RUN)),
                ("EMERGENCY_STOP", u64::from(state_flags::EMERGENCY_STOP)),
                ("WATCHDOG_HALT", u64::from(state_flags::WATCHDOG_HALT)),
            ],
        },
        ConstantGroup {
            name: "truth_phase",
            doc: "values of GroundTruthMsg.phase",
            values: vec![
                ("FOLLOWING", u64::from(truth_phase::FOLLOWING)),
                ("DEVIATING", u64::from(truth_phase::DEVIATING)),
                ("RETURNING", u64::from(truth_phase::RETURNING)),
                ("DONE", u64::from(truth_phase::DONE)),
            ],
        },
        ConstantGroup {
            name: "command_mode",
            doc: "values of CommandMsg.mode",
            values: vec![
                ("VELOCITY", u64::from(command_mode::VELOCITY)),
                ("HALT", u64::from(command_mode::HALT)),
            ],
        },
    ]
}

fn c_value(v: u64) -> String {
    if v == u64::MAX {
        "UINT64_MAX".into()
    } else {
        format!("{v}u")
    }
}

const GENERATED: &str = "Generated from the Rust layout by shm_types::layout — do not edit; \
regenerate with: UPDATE_BINDINGS=1 cargo test --release -p shm-types --test bindings";

/// The C header (`bindings/c/teleop_contract.h`): the three structs, the constants and
/// the type names, with `_Static_assert`s on every size and offset.
pub fn c_header() -> String {
    let mut h = String::new();
    let _ = writeln!(h, "/* teleop_contract.h — the driver contract v{CONTRACT_VERSION} of the assistive teleoperation loop (docs/DRIVER.md). */");
    let _ = writeln!(h, "/* {GENERATED} */");
    h.push_str("#ifndef TELEOP_CONTRACT_H\n#define TELEOP_CONTRACT_H\n\n#include <stdint.h>\n\n");
    for g in constants() {
        let _ = writeln!(h, "/* {}: {} */", g.name, g.doc);
        let prefix = if g.name == "contract" {
            "TELEOP_".to_string()
        } else {
            format!("TELEOP_{}_", g.name.to_uppercase())
        };
        for (n, v) in &g.values {
            let _ = writeln!(h, "#define {prefix}{n} {}", c_value(*v));
        }
        h.push('\n');
    }
    h.push_str("/* Service names: teleop/<run>/<channel> and its event service teleop/<run>/<channel>/wake. */\n");
    for m in messages() {
        let upper = m.channel.to_uppercase();
        let _ = writeln!(h, "#define TELEOP_CHANNEL_{upper} \"{}\"", m.channel);
        let _ = writeln!(h, "#define TELEOP_TYPE_NAME_{upper} \"{}\"", m.type_name);
    }
    h.push('\n');
    for m in messages() {
        let _ = writeln!(
            h,
            "/* {} on teleop/<run>/{}: {} bytes, aligned to {}; iceoryx2 type name \"{}\".{} */",
            m.name,
            m.channel,
            m.size,
            m.align,
            m.type_name,
            m.optional
                .map(|why| format!(" OPTIONAL: {why}."))
                .unwrap_or_default()
        );
        let _ = writeln!(h, "typedef struct {} {{", m.name);
        for f in &m.fields {
            if f.array {
                let _ = writeln!(
                    h,
                    "    {} {}[{}]; /* offset {} */",
                    f.scalar.c(),
                    f.name,
                    f.count,
                    f.offset
                );
            } else {
                let _ = writeln!(
                    h,
                    "    {} {}; /* offset {} */",
                    f.scalar.c(),
                    f.name,
                    f.offset
                );
            }
        }
        let _ = writeln!(h, "}} {};\n", m.name);
    }
    h.push_str("#if defined(__cplusplus)\n#define TELEOP_STATIC_ASSERT static_assert\n#else\n#define TELEOP_STATIC_ASSERT _Static_assert\n#endif\n");
    h.push_str("#include <stddef.h>\n");
    for m in messages() {
        let _ = writeln!(
            h,
            "TELEOP_STATIC_ASSERT(sizeof({0}) == {1}, \"{0} size\");",
            m.name, m.size
        );
        let _ = writeln!(
            h,
            "TELEOP_STATIC_ASSERT(_Alignof({0}) == {1}, \"{0} alignment\");",
            m.name, m.align
        );
        for f in &m.fields {
            let _ = writeln!(
                h,
                "TELEOP_STATIC_ASSERT(offsetof({0}, {1}) == {2}, \"{0}.{1} offset\");",
                m.name, f.name, f.offset
            );
        }
    }
    h.push_str("\n#endif /* TELEOP_CONTRACT_H */\n");
    h
}

/// The Python module (`bindings/python/teleop_contract.py`): `ctypes` structures whose
/// `type_name()` is the iceoryx2 type name (the iceoryx2 Python package reads it), the
/// constants as classes, the service names and the arm identity.
pub fn python_module() -> String {
    let mut p = String::new();
    let _ = writeln!(
        p,
        "\"\"\"The driver contract v{CONTRACT_VERSION} of the assistive teleoperation loop (docs/DRIVER.md) for Python.\n\n{GENERATED}\n\nctypes structures with the Rust messages' C layout (each with the iceoryx2 type name the\niceoryx2 Python package reads from `type_name()`), the contract's constants, the service\nnames and the arm identity. Needs only the standard library.\n\"\"\"\n"
    );
    p.push_str("import ctypes\nimport json\nimport math\nimport struct\n\n");
    for g in constants() {
        if g.name == "contract" {
            let _ = writeln!(p, "# {}: {}", g.name, g.doc);
            for (n, v) in &g.values {
                let _ = writeln!(p, "{n} = {v}");
            }
            p.push('\n');
        }
    }
    for g in constants() {
        if g.name == "contract" {
            continue;
        }
        let class: String = g
            .name
            .split('_')
            .map(|w| {
                let mut c = w.chars();
                c.next()
                    .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
                    .unwrap_or_default()
            })
            .collect();
        let _ = writeln!(
            p,
            "\nclass {class}:\n    \"\"\"{}.\"\"\"\n",
            capitalise(g.doc)
        );
        for (n, v) in &g.values {
            let _ = writeln!(p, "    {n} = {v}");
        }
        p.push('\n');
    }
    for m in messages() {
        let _ = writeln!(
            p,
            "\nclass {}(ctypes.Structure):\n    \"\"\"On teleop/<run>/{}: {} bytes, aligned to {}.{}\"\"\"\n",
            m.name,
            m.channel,
            m.size,
            m.align,
            m.optional
                .map(|why| format!(" OPTIONAL: {why}."))
                .unwrap_or_default()
        );
        p.push_str("    _fields_ = [\n");
        for f in &m.fields {
            if f.array {
                let _ = writeln!(
                    p,
                    "        (\"{}\", {} * {}),  # offset {}",
                    f.name,
                    f.scalar.ctypes(),
                    f.count,
                    f.offset
                );
            } else {
                let _ = writeln!(
                    p,
                    "        (\"{}\", {}),  # offset {}",
                    f.name,
                    f.scalar.ctypes(),
                    f.offset
                );
            }
        }
        p.push_str("    ]\n\n    @staticmethod\n    def type_name() -> str:\n");
        let _ = writeln!(p, "        return \"{}\"\n", m.type_name);
    }
    p.push_str("\n# Every message: (class, size, alignment, [(field, offset, size), ...]) as Rust lays it out.\nLAYOUT = {\n");
    for m in messages() {
        let _ = write!(
            p,
            "    \"{}\": ({}, {}, {}, [",
            m.name, m.name, m.size, m.align
        );
        let fields: Vec<String> = m
            .fields
            .iter()
            .map(|f| format!("(\"{}\", {}, {})", f.name, f.offset, f.size))
            .collect();
        let _ = writeln!(p, "{}]),", fields.join(", "));
    }
    p.push_str("}\n");
    p.push_str(PYTHON_FUNCTIONS);
    p
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}

const PYTHON_FUNCTIONS: &str = r#"

def service_names(run: str) -> dict:
    """The run's services: {"state": "teleop/<run>/state", "state/wake": ..., ...}; "truth"
    is optional (published by plant-sim only)."""
    ok = 1 <= len(run) <= 64 and all(c.isascii() and (c.isalnum() or c in "_-") for c in run)
    if not ok:
        raise ValueError(f"run prefix {run!r} must be 1-64 characters of A-Z a-z 0-9 _ -")
    names = {}
    for channel in ("state", "command", "intent", "truth"):
        names[channel] = f"teleop/{run}/{channel}"
        names[channel + "/wake"] = f"teleop/{run}/{channel}/wake"
    return names


JOINT_FIELDS = (
    "a", "alpha", "d", "theta_offset", "min_position", "max_position",
    "max_velocity", "max_acceleration", "max_torque", "link_mass",
)


def arm_id(description: dict) -> int:
    """The arm's identity (PlantStateMsg.arm_id) from a parsed arm description file: FNV-1a
    64 over every number rounded to whole nano-units as a little-endian int64, in the order
    joints x JOINT_FIELDS, sensor_offset, tool_offset, tool_mass, home; never 0."""
    values = [j[f] for j in description["joints"] for f in JOINT_FIELDS]
    values += [description["sensor_offset"], description["tool_offset"], description["tool_mass"]]
    values += list(description["home"])
    h = 0xCBF29CE484222325
    for v in values:
        v = float(v)
        if not math.isfinite(v) or abs(v) > 1e6:
            raise ValueError(f"arm description value {v} must be finite and within ±1e6")
        for b in struct.pack("<q", round(v * 1e9)):
            h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return max(h, 1)


def load_arm(path: str) -> dict:
    """Reads an arm description file (JSON); checks only what arm_id needs."""
    with open(path, encoding="utf-8") as f:
        description = json.load(f)
    if len(description.get("joints", [])) != JOINTS:
        raise ValueError(f"arm file {path}: joints: {len(description.get('joints', []))} given, the contract carries exactly {JOINTS}")
    return description
"#;

/// The layout tables of docs/DRIVER.md (between its `BEGIN GENERATED LAYOUT` and `END
/// GENERATED LAYOUT` markers).
pub fn markdown_tables() -> String {
    let mut d = String::new();
    let _ = writeln!(d, "<!-- {GENERATED} -->\n");
    for m in messages() {
        let _ = writeln!(
            d,
            "**`{}`** on `teleop/<run>/{}` — {} bytes, alignment {}, iceoryx2 type name `{}`{}\n",
            m.name,
            m.channel,
            m.size,
            m.align,
            m.type_name,
            m.optional
                .map(|why| format!(" — **OPTIONAL**: {why}"))
                .unwrap_or_default()
        );
        d.push_str("| offset | size | field | Rust type | C type |\n|---:|---:|---|---|---|\n");
        for f in &m.fields {
            let c = if f.array {
                format!("{}[{}]", f.scalar.c(), f.count)
            } else {
                f.scalar.c().to_string()
            };
            let _ = writeln!(
                d,
                "| {} | {} | `{}` | `{}` | `{}` |",
                f.offset,
                f.size,
                f.name,
                f.rust_type(),
                c
            );
        }
        d.push('\n');
    }
    d.push_str("**Constants**\n\n| group | name | value |\n|---|---|---:|\n");
    for g in constants() {
        for (n, v) in &g.values {
            let v = if *v == u64::MAX {
                "2⁶⁴ − 1 (`u64::MAX`)".to_string()
            } else {
                v.to_string()
            };
            let _ = writeln!(d, "| `{}` | `{}` | {} |", g.name, n, v);
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_tile_each_message_without_gaps_or_overlaps() {
        for m in messages() {
            let mut end = 0;
            for f in &m.fields {
                assert_eq!(f.offset, end, "{}.{} starts after a gap", m.name, f.name);
                assert_eq!(
                    f.offset % f.scalar.size(),
                    0,
                    "{}.{} aligned",
                    m.name,
                    f.name
                );
                end = f.offset + f.size;
            }
            assert_eq!(end, m.size, "{}: fields end before the struct", m.name);
            assert_eq!(m.align, 8, "{}", m.name);
            assert!(m.type_name.ends_with(&format!("::v{CONTRACT_VERSION}")));
        }
    }

    #[test]
    fn field_types_come_from_the_rust_types() {
        let [state, command, _, truth] = messages();
        let f = |m: &MessageLayout, n: &str| *m.fields.iter().find(|f| f.name == n).unwrap();
        assert_eq!(f(&state, "raw_counts").rust_type(), "[i16; 6]");
        assert_eq!(f(&state, "filter_id").rust_type(), "u8");
        assert_eq!(f(&state, "tool_orientation").rust_type(), "[f64; 4]");
        assert_eq!(f(&command, "mode").rust_type(), "u32");
        assert_eq!(f(&truth, "sub_task").rust_type(), "i32");
        assert_eq!(f(&truth, "sub_task").scalar.c(), "int32_t");
        // Only the truth is optional for a driver.
        let optional: Vec<&str> = messages()
            .iter()
            .filter(|m| m.optional.is_some())
            .map(|m| m.channel)
            .collect();
        assert_eq!(optional, ["truth"]);
    }
}
