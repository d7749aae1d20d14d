//! The C header, the Python module and docs/DRIVER.md's layout tables against the Rust
//! layout.
//!
//! - The checked-in files must be exactly what [`shm_types::layout`] generates from the
//!   current messages (`UPDATE_BINDINGS=1` rewrites them instead of failing).
//! - Independently of the generator: the header, compiled by the machine's C compiler,
//!   prints `sizeof`, `_Alignof`, `offsetof` of every field and every constant, and the
//!   Python module, loaded by `python3`, prints `ctypes.sizeof`, `ctypes.alignment`, every
//!   field's offset and size, its `type_name()` and every constant; both must match what
//!   Rust prints from `size_of` / `offset_of!`.

use shm_types::layout::{self, constants, messages};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

const BEGIN: &str = "<!-- BEGIN GENERATED LAYOUT -->\n";
const END: &str = "<!-- END GENERATED LAYOUT -->";

/// DRIVER.md with its generated section replaced by `tables`.
fn driver_md_with(text: &str, tables: &str) -> Result<String, String> {
    let start = text
        .find(BEGIN)
        .ok_or("docs/DRIVER.md has no BEGIN GENERATED LAYOUT marker")?
        + BEGIN.len();
    let end = text[start..]
        .find(END)
        .ok_or("docs/DRIVER.md has no END GENERATED LAYOUT marker")?
        + start;
    Ok(format!("{}{}{}", &text[..start], tables, &text[end..]))
}

#[test]
fn checked_in_bindings_are_what_the_rust_layout_generates() {
    let update = std::env::var_os("UPDATE_BINDINGS").is_some_and(|v| v == "1");
    let md_path = root().join("docs/DRIVER.md");
    let md = std::fs::read_to_string(&md_path).unwrap();
    let files = [
        (
            root().join("bindings/c/teleop_contract.h"),
            layout::c_header(),
        ),
        (
            root().join("bindings/python/teleop_contract.py"),
            layout::python_module(),
        ),
        (
            md_path.clone(),
            driver_md_with(&md, &layout::markdown_tables()).unwrap(),
        ),
    ];
    let mut stale = Vec::new();
    for (path, want) in files {
        let have = std::fs::read_to_string(&path).unwrap_or_default();
        if have != want {
            if update {
                std::fs::create_dir_all(path.parent().unwrap()).unwrap();
                std::fs::write(&path, want).unwrap();
                eprintln!("rewrote {}", path.display());
            } else {
                stale.push(path.display().to_string());
            }
        }
    }
    assert!(
        stale.is_empty(),
        "out of date with the Rust layout: {stale:?}; regenerate with \
         UPDATE_BINDINGS=1 cargo test --release -p shm-types --test bindings"
    );
}

/// What every binding must print: one line per message, field and constant.
fn rust_facts() -> Vec<String> {
    let mut lines = Vec::new();
    for m in messages() {
        lines.push(format!("{} size {} align {}", m.name, m.size, m.align));
        for f in &m.fields {
            lines.push(format!(
                "{}.{} offset {} size {}",
                m.name, f.name, f.offset, f.size
            ));
        }
    }
    for g in constants() {
        for (n, v) in &g.values {
            lines.push(format!("{}.{} = {}", g.name, n, v));
        }
    }
    lines
}

fn type_name_facts() -> Vec<String> {
    messages()
        .iter()
        .map(|m| format!("{} type_name {}", m.name, m.type_name))
        .collect()
}

fn lines(out: std::process::Output, what: &str) -> Vec<String> {
    assert!(
        out.status.success(),
        "{what} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

#[test]
fn the_c_header_compiles_and_agrees_with_the_rust_layout() {
    let dir = std::env::temp_dir().join(format!("teleop-cbind-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut c = String::from(
        "#include <stdio.h>\n#include <stddef.h>\n#include \"teleop_contract.h\"\nint main(void) {\n",
    );
    for m in messages() {
        c.push_str(&format!(
            "  printf(\"{0} size %zu align %zu\\n\", sizeof({0}), (size_t)_Alignof({0}));\n",
            m.name
        ));
        for f in &m.fields {
            c.push_str(&format!(
                "  printf(\"{0}.{1} offset %zu size %zu\\n\", offsetof({0}, {1}), sizeof((({0}*)0)->{1}));\n",
                m.name, f.name
            ));
        }
    }
    for g in constants() {
        let prefix = if g.name == "contract" {
            "TELEOP_".to_string()
        } else {
            format!("TELEOP_{}_", g.name.to_uppercase())
        };
        for (n, _) in &g.values {
            c.push_str(&format!(
                "  printf(\"{}.{} = %llu\\n\", (unsigned long long)({prefix}{n}));\n",
                g.name, n
            ));
        }
    }
    for m in messages() {
        c.push_str(&format!(
            "  printf(\"{} type_name %s\\n\", TELEOP_TYPE_NAME_{});\n",
            m.name,
            m.channel.to_uppercase()
        ));
    }
    c.push_str("  return 0;\n}\n");
    let src = dir.join("check.c");
    let exe = dir.join("check");
    std::fs::write(&src, c).unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let built = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Werror", "-I"])
        .arg(root().join("bindings/c"))
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C compiler {cc}: {e}"));
    assert!(
        built.status.success(),
        "the header does not compile: {}",
        String::from_utf8_lossy(&built.stderr)
    );
    let got = lines(Command::new(&exe).output().unwrap(), "the C check");
    let mut want = rust_facts();
    want.extend(type_name_facts());
    assert_eq!(got, want);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_python_module_agrees_with_the_rust_layout() {
    let script = r#"
import ctypes, sys
import teleop_contract as t
groups = {"contract": t, "joint_status": t.JointStatus, "state_flags": t.StateFlags, "command_mode": t.CommandMode, "truth_phase": t.TruthPhase}
for name, (cls, size, align, fields) in t.LAYOUT.items():
    print(f"{name} size {ctypes.sizeof(cls)} align {ctypes.alignment(cls)}")
    declared = [f[0] for f in cls._fields_]
    assert declared == [f[0] for f in fields], (name, declared)
    for field, _, _ in fields:
        d = getattr(cls, field)
        print(f"{name}.{field} offset {d.offset} size {d.size}")
for line in sys.stdin:
    group, name = line.split()
    print(f"{group}.{name} = {getattr(groups[group], name)}")
for name, (cls, _, _, _) in t.LAYOUT.items():
    print(f"{name} type_name {cls.type_name()}")
"#;
    let mut child = Command::new("python3")
        .arg("-c")
        .arg(script)
        .env("PYTHONPATH", root().join("bindings/python"))
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("python3 runs");
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().unwrap();
        for g in constants() {
            for (n, _) in &g.values {
                writeln!(stdin, "{} {}", g.name, n).unwrap();
            }
        }
    }
    let got = lines(child.wait_with_output().unwrap(), "the Python check");
    let mut want = rust_facts();
    want.extend(type_name_facts());
    assert_eq!(got, want);
}

#[test]
fn the_python_arm_id_is_the_rust_identity() {
    let arm = shm_types::arm::ArmDescription::powercube();
    let mut moved = arm;
    moved.tool_offset = 0.123456789;
    moved.joints[2].min_position = -1.5;
    for a in [arm, moved] {
        let json = serde_json::to_string(&a).unwrap();
        let out = Command::new("python3")
            .arg("-c")
            .arg("import json, sys, teleop_contract as t; print(t.arm_id(json.loads(sys.argv[1])))")
            .arg(&json)
            .env("PYTHONPATH", root().join("bindings/python"))
            .output()
            .expect("python3 runs");
        let got = lines(out, "python arm_id");
        assert_eq!(got, [a.identity().to_string()]);
    }
}
