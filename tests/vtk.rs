//! `--vtk DIR`: the ParaView collection of a real run, read back with vtkio and, when
//! Python's meshio is installed (`pip install meshio`), with `tests/check_vtk.py`; without
//! meshio those checks are skipped with a note.
#![allow(clippy::unwrap_used)]

use spt_vcc::model::preset::Preset;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use vtkio::model::{Attribute, DataSet, Piece, UnstructuredGridPiece, Vtk};

mod common;
use common::{root, spt_vcc};

/// One `<DataSet …/>` of the collection.
#[derive(Debug)]
struct Entry {
    time: f64,
    part: u32,
    file: String,
}

/// The collection's entries, in file order.
fn collection(dir: &Path) -> Vec<Entry> {
    let text = std::fs::read_to_string(dir.join("run.pvd")).unwrap();
    assert!(text.contains("type=\"Collection\"") && text.trim_end().ends_with("</VTKFile>"));
    let attr = |line: &str, name: &str| -> String {
        let key = format!(" {name}=\"");
        let start = line.find(&key).unwrap() + key.len();
        line[start..].split('"').next().unwrap().to_string()
    };
    text.lines()
        .filter(|l| l.contains("<DataSet "))
        .map(|l| Entry {
            time: attr(l, "timestep").parse().unwrap(),
            part: attr(l, "part").parse().unwrap(),
            file: attr(l, "file"),
        })
        .collect()
}

fn read_piece(path: &Path) -> UnstructuredGridPiece {
    let vtk = Vtk::import(path).unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
    match vtk.data {
        DataSet::UnstructuredGrid { mut pieces, .. } => match pieces.remove(0) {
            Piece::Inline(p) => *p,
            other => panic!("{}: piece {other:?}", path.display()),
        },
        other => panic!("{}: {other:?}", path.display()),
    }
}

fn point_array(p: &UnstructuredGridPiece, name: &str) -> vtkio::model::IOBuffer {
    p.data
        .point
        .iter()
        .find_map(|a| match a {
            Attribute::DataArray(d) if d.name == name => Some(d.data.clone()),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no point array {name}"))
}

fn files_named(dir: &Path, prefix: &str) -> usize {
    std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            let name = e.as_ref().unwrap().file_name();
            let name = name.to_string_lossy();
            name.starts_with(prefix) && name.ends_with(".vtu")
        })
        .count()
}

/// Runs `tests/check_vtk.py` when meshio is installed; says so and returns otherwise.
fn meshio_check(dir: &Path, expect: serde_json::Value) {
    let here = Command::new("python3")
        .args(["-c", "import meshio"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !here {
        eprintln!("note: Python's meshio is not installed (pip install meshio); skipping the meshio check");
        return;
    }
    let out = Command::new("python3")
        .arg(root().join("tests/check_vtk.py"))
        .arg(dir)
        .arg(expect.to_string())
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "check_vtk.py failed:\n{text}");
    eprintln!("{}", text.trim());
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// A `tiny` run: one particle file per frame the summary counts, every particle in each,
/// radii that end (and stay, once reached) at the specimen's, the rod's last tip where the
/// summary puts it, and strictly increasing times.
#[test]
fn tiny_run_writes_one_time_series_for_paraview() {
    let tmp = tempfile::tempdir().unwrap();
    let (out, vtk) = (tmp.path().join("out"), tmp.path().join("vtk"));
    let o = spt_vcc()
        .args([
            "run",
            "presets/tiny.toml",
            "--quiet",
            "--set",
            "record.every_steps=500",
        ])
        .arg("--out")
        .arg(&out)
        .arg("--checkpoints")
        .arg(tmp.path().join("ck"))
        .arg("--vtk")
        .arg(&vtk)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    let frames = s["run"]["frames"].as_u64().unwrap() as usize;
    let particles = s["particles"].as_u64().unwrap() as usize;
    assert!(frames > 10, "{frames} frames");

    assert_eq!(files_named(&vtk, "particles_"), frames);
    let entries = collection(&vtk);
    let of_part = |k: u32| -> Vec<&Entry> { entries.iter().filter(|e| e.part == k).collect() };
    let (grains, walls, rods) = (of_part(0), of_part(1), of_part(2));
    assert_eq!(grains.len(), frames);
    assert_eq!(walls.len(), frames);
    // The rod from installation on, in the last frame too.
    assert!(
        !rods.is_empty() && rods.len() < frames,
        "{} rod files",
        rods.len()
    );
    assert_eq!(rods.last().unwrap().time, grains.last().unwrap().time);
    assert!(
        grains.windows(2).all(|w| w[1].time > w[0].time),
        "times do not increase strictly"
    );

    // The specimen's radii by particle id.
    let p = Preset::load(&root().join("presets/tiny.toml"), &[]).unwrap();
    let (_, _, radii) = spt_vcc::model::scene::specimen_world(&p).unwrap();
    let mut reached = None;
    for (k, e) in grains.iter().enumerate() {
        let piece = read_piece(&vtk.join(&e.file));
        assert_eq!(piece.num_points(), particles, "{}", e.file);
        let r: Vec<f32> = point_array(&piece, "radius").cast_into().unwrap();
        let ids: Vec<u32> = point_array(&piece, "id").cast_into().unwrap();
        let expected: Vec<f32> = ids.iter().map(|&i| radii[i as usize] as f32).collect();
        if r == expected {
            reached.get_or_insert(k);
        } else {
            assert!(
                reached.is_none(),
                "{}: radii changed after reaching the specimen's",
                e.file
            );
            // Before that, the radii grow towards the specimen's (expansion).
            assert!(r.iter().zip(&expected).all(|(a, b)| a <= b), "{}", e.file);
        }
    }
    assert!(reached.is_some(), "no frame has the specimen's radii");

    let install_tip = s["install"]["tip_z"].as_f64().unwrap();
    let penetration: f64 = s["blows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["penetration"].as_f64().unwrap())
        .sum();
    // Seating sinks the rod before the first blow; with the lid held the sets relative to the
    // top plate are the tip's own moves.
    let sink = s["seating"]["sink"].as_f64().unwrap_or(0.0);
    let tip = install_tip - sink - penetration;
    let rod = read_piece(&vtk.join(&rods.last().unwrap().file));
    let z: Vec<f64> = rod.points.cast_into().unwrap();
    let lowest = z.chunks(3).map(|c| c[2]).fold(f64::INFINITY, f64::min);
    assert!(
        (lowest - tip).abs() < 1e-9,
        "last rod tip {lowest} m, summary {tip} m"
    );

    meshio_check(
        &vtk,
        serde_json::json!({ "frames": frames, "particles": particles, "tip_z": tip }),
    );
}

/// SIGINT midway through a `quick` run: the collection lists exactly the particle files
/// written, each of which parses, and no temporary file is left.
#[cfg(unix)]
#[test]
fn sigint_leaves_a_collection_of_complete_files() {
    let tmp = tempfile::tempdir().unwrap();
    let (out, vtk) = (tmp.path().join("out"), tmp.path().join("vtk"));
    let mut child = spt_vcc()
        .args([
            "run",
            "presets/quick.toml",
            "--quiet",
            "--set",
            "record.every_steps=50",
        ])
        .arg("--out")
        .arg(&out)
        .arg("--checkpoints")
        .arg(tmp.path().join("ck"))
        .arg("--vtk")
        .arg(&vtk)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let start = Instant::now();
    for line in lines.by_ref() {
        if line.unwrap().contains("radius expansion started") {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(60));
    }
    std::thread::sleep(Duration::from_secs(3));
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    for _ in lines {}
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let s = summary(&out);
    assert_eq!(s["run"]["cancelled"], serde_json::Value::Bool(true));
    let frames = s["run"]["frames"].as_u64().unwrap() as usize;
    assert!(frames > 0);

    let entries = collection(&vtk);
    let listed = entries.iter().filter(|e| e.part == 0).count();
    assert_eq!(listed, frames);
    assert_eq!(files_named(&vtk, "particles_"), frames);
    for e in &entries {
        read_piece(&vtk.join(&e.file));
    }
    let leftovers: Vec<PathBuf> = std::fs::read_dir(&vtk)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".part"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    eprintln!("SIGINT after {frames} frames");
    meshio_check(&vtk, serde_json::json!({ "frames": frames }));
}

/// A folder that holds anything, or cannot be a folder, is refused by name before any
/// work: no summary is written.
#[test]
fn a_used_or_impossible_folder_is_refused_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let used = tmp.path().join("used");
    std::fs::create_dir(&used).unwrap();
    std::fs::write(used.join("old.vtu"), b"").unwrap();
    let file = tmp.path().join("a-file");
    std::fs::write(&file, b"").unwrap();
    for dir in [used.clone(), file.join("sub")] {
        let out = tmp.path().join("out");
        let o = spt_vcc()
            .args(["run", "presets/tiny.toml", "--no-checkpoints", "--out"])
            .arg(&out)
            .arg("--vtk")
            .arg(&dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(&dir.display().to_string()), "{err}");
        assert!(!out.exists(), "work was done before the refusal: {err}");
    }
    // A study checks each case's folder before its first case.
    let cases = tmp.path().join("cases");
    std::fs::create_dir_all(cases.join("case-1")).unwrap();
    std::fs::write(cases.join("case-1/old.vtu"), b"").unwrap();
    let o = spt_vcc()
        .args([
            "study",
            "presets/tiny.toml",
            "--set",
            "sweep.eta_d=[0.9, 1.0]",
            "--out",
        ])
        .arg(tmp.path().join("study"))
        .arg("--vtk")
        .arg(&cases)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&cases.join("case-1").display().to_string()),
        "{err}"
    );
    assert!(!tmp.path().join("study").exists(), "{err}");
}

/// `study --vtk DIR`: each case's collection in DIR/case-K/.
#[test]
fn study_writes_a_collection_per_case() {
    let tmp = tempfile::tempdir().unwrap();
    let vtk = tmp.path().join("vtk");
    let o = spt_vcc()
        .args([
            "study",
            "presets/tiny.toml",
            "--set",
            "sweep.eta_d=[0.9, 1.0]",
            "--set",
            "record.every_steps=2000",
            "--out",
        ])
        .arg(tmp.path().join("study"))
        .arg("--checkpoints")
        .arg(tmp.path().join("ck"))
        .arg("--vtk")
        .arg(&vtk)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for k in 0..2 {
        let dir = vtk.join(format!("case-{k}"));
        let case: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(
                tmp.path()
                    .join(format!("study/cases/eta{}-l10-seed1.json", [0.9, 1.0][k])),
            )
            .unwrap(),
        )
        .unwrap();
        let frames = case["summary"]["run"]["frames"].as_u64().unwrap() as usize;
        assert!(frames > 0);
        let entries = collection(&dir);
        assert_eq!(entries.iter().filter(|e| e.part == 0).count(), frames);
        assert_eq!(files_named(&dir, "particles_"), frames, "case {k}");
    }
}
