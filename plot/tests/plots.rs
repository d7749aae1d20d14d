//! Each plot of a recording is drawn from a small synthetic recording: valid PNGs of the
//! stated size with real content (many colours, a fair share of ink), small files; the
//! `teleop-plot` binary draws them from a run folder and refuses a file that is not MCAP.

use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::task::TaskDescription;
use std::path::{Path, PathBuf};
use teleop_record::{Recorder, RecordingInfo, Truth};

/// Six sub-tasks of 400 ticks along the planar task's path; the recogniser "knows" the
/// state after a delay, the CUSUM statistic ramps up and alarms after each change.
fn synthetic_recording(dir: &Path) -> PathBuf {
    let task = TaskDescription::builtin("planar").unwrap();
    let path = task.trained_path();
    let n = 2400u64;
    let file = dir.join("run.mcap");
    let mut info = RecordingInfo::new("plot test", "lockstep", 1000.0, "planar");
    info.task_json = Some(task.to_json());
    let mut rec = Recorder::create(&file, &info).unwrap();
    let mut log_likelihood = 0.0;
    for k in 0..n {
        let time = k as f64 * 0.001;
        let sub_task = (k / 400) as usize;
        let s = path.length() * k as f64 / n as f64;
        let p = path.point_at(s);
        let state = PlantStateMsg {
            sequence: k,
            time,
            period: 0.001,
            publish_ns: 1_000_000 + k * 1000,
            tool_position: [p[0], p[1] + 0.004 * (k as f64 * 0.05).sin(), p[2]],
            ..Default::default()
        };
        rec.state(&state).unwrap();
        let believed = if k % 400 < 60 && sub_task > 0 {
            sub_task - 1
        } else {
            sub_task
        };
        let mut intent = IntentMsg {
            sequence: k,
            time,
            send_ns: state.publish_ns + 10,
            symbols: k + 1,
            state_count: 6,
            gesteme_count: task.gestemes.len() as u32,
            most_probable: believed as u32,
            cusum_alarm: u32::from(k % 400 == 70 && k > 400),
            cusum_statistic: if k % 400 < 70 && k > 400 {
                (k % 400) as f64 * 0.05
            } else {
                0.0
            },
            ..Default::default()
        };
        for i in 0..6 {
            intent.state_probs[i] = if i == believed { 0.9 } else { 0.02 };
        }
        let g = task.gesteme_of_state(believed);
        for i in 0..task.gestemes.len() {
            intent.gesteme_probs[i] = if i == g { 0.95 } else { 0.05 / 2.0 };
        }
        log_likelihood += (0.6f64).ln();
        intent.log_likelihood = log_likelihood;
        rec.intent(&intent).unwrap();
        rec.command(&CommandMsg {
            sequence: k,
            time,
            send_ns: state.publish_ns + 20,
            ..Default::default()
        })
        .unwrap();
        let truth = Truth {
            sequence: k,
            time,
            sub_task: sub_task as i32,
            phase: u8::from((900..1100).contains(&k)),
            hand_force: [1.0, 0.0, 0.0],
            following: !(900..1100).contains(&k),
        };
        rec.truth(&truth, state.publish_ns).unwrap();
    }
    rec.finish().unwrap();
    file
}

/// Width, height, distinct colours and the share of non-white pixels of a PNG.
fn inspect(file: &Path) -> (u32, u32, usize, f64) {
    let bytes = std::fs::read(file).unwrap();
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{}: not a PNG",
        file.display()
    );
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut buf).unwrap();
    let channels = frame.color_type.samples();
    let pixels: Vec<&[u8]> = buf[..frame.buffer_size()].chunks(channels).collect();
    let colours: std::collections::HashSet<&[u8]> = pixels.iter().copied().collect();
    let ink = pixels.iter().filter(|p| p[..3] != [255, 255, 255]).count();
    (
        frame.width,
        frame.height,
        colours.len(),
        ink as f64 / pixels.len() as f64,
    )
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("teleop-plot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn each_plot_of_a_recording_is_a_small_png_with_content() {
    let dir = temp("lib");
    let file = synthetic_recording(&dir);
    let recording = teleop_record::read(&file).unwrap();
    let task = recording.info.task().unwrap();
    let files = teleop_plot::recording::plot_recording(&recording, &task, &dir).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["lhmm.png", "cusum.png", "tool_path.png"]);
    for f in &files {
        let (w, h, colours, ink) = inspect(f);
        let size = std::fs::metadata(f).unwrap().len();
        assert!(w >= 600 && h >= 300, "{}: {w}×{h}", f.display());
        // Text, axes, several series and shading: many colours, a fair share of ink.
        assert!(colours >= 8, "{}: {colours} colours", f.display());
        assert!(
            ink > 0.02,
            "{}: {:.3} of the pixels drawn",
            f.display(),
            ink
        );
        assert!(size < 120_000, "{}: {size} bytes", f.display());
    }
    // The stacked figure shades the true sub-task: more ink than the plain CUSUM plot.
    assert!(inspect(&files[0]).3 > inspect(&files[1]).3);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_binary_plots_a_run_folder_and_refuses_a_non_mcap_file() {
    let dir = temp("bin");
    synthetic_recording(&dir);
    let exe = env!("CARGO_BIN_EXE_teleop-plot");
    let out = std::process::Command::new(exe).arg(&dir).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["lhmm.png", "cusum.png", "tool_path.png"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let bogus = dir.join("ticks.csv");
    std::fs::write(&bogus, "sequence,time\n0,0\n").unwrap();
    let out = std::process::Command::new(exe)
        .arg(&bogus)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not an MCAP file"), "{err}");
    let help = std::process::Command::new(exe)
        .arg("--help")
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&help.stdout).contains("run folder"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Checks the geometry a reader relies on: the legend's box lies beside the plotting
/// area, never on it, and inside the picture.
fn legend_beside_the_data(what: &str, layout: &teleop_plot::layout::Layout, size: (i32, i32)) {
    let legend = layout.legend.unwrap_or_else(|| panic!("{what}: no legend"));
    assert!(
        !legend.overlaps(&layout.plot),
        "{what}: the legend {legend:?} covers the plotting area {:?}",
        layout.plot
    );
    assert!(
        legend.x0 >= 0 && legend.y0 >= 0 && legend.x1 <= size.0 && legend.y1 <= size.1,
        "{what}: the legend {legend:?} leaves the {size:?} picture"
    );
}

/// One metre is as many pixels along x as along y (within half a percent).
fn equal_scale(what: &str, layout: &teleop_plot::layout::Layout) {
    let (ux, uy) = layout.units_per_pixel();
    assert!(
        ((ux - uy) / ux).abs() < 0.005,
        "{what}: {ux:.3e} m/px along x but {uy:.3e} along y"
    );
}

#[test]
fn spatial_plots_keep_equal_scale_and_every_legend_sits_beside_the_data() {
    let dir = temp("layout");
    let file = synthetic_recording(&dir);
    let recording = teleop_record::read(&file).unwrap();
    let task = recording.info.task().unwrap();
    let options = teleop_plot::recording::PlotOptions {
        cusum_threshold: Some(6.0),
    };
    let plots =
        teleop_plot::recording::plot_recording_with(&recording, &task, &dir, &options).unwrap();
    equal_scale("tool_path.png", &plots.tool_path);
    legend_beside_the_data("tool_path.png", &plots.tool_path, (960, 700));
    for (k, l) in plots.lhmm.iter().enumerate() {
        legend_beside_the_data(&format!("lhmm.png panel {k}"), l, (1200, 900));
    }
    legend_beside_the_data("cusum.png", &plots.cusum, (1200, 380));
    // The threshold is drawn inside the range shown.
    assert!(plots.cusum.y_range.0 < 6.0 && 6.0 < plots.cusum.y_range.1);

    // The run folder's plots, from ticks with a transit (no sub-task) between two passes.
    let path = task.trained_path();
    let ticks: Vec<teleop_plot::run::RunTick> = (0..3000)
        .map(|k| {
            let s = path.length() * (k % 1500) as f64 / 1500.0;
            let p = path.point_at(s);
            let mut probs = [0.0; shm_types::task::MAX_TASK_STATES];
            probs[(k / 250) % 6] = 1.0;
            teleop_plot::run::RunTick {
                time: k as f64 * 0.01,
                tool: p,
                sub_task: if (1400..1600).contains(&k) {
                    -1
                } else {
                    ((k % 1500) / 250) as i32
                },
                probs,
            }
        })
        .collect();
    let run = teleop_plot::run::plot_run_layouts(&dir, &task, &ticks).unwrap();
    equal_scale("path.png", &run.path);
    legend_beside_the_data("path.png", &run.path, (1000, 760));
    legend_beside_the_data(
        "state_probabilities.png",
        &run.probabilities,
        (1300, 200 + 90 * 6),
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
