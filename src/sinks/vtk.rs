//! ParaView output, the only module that imports `vtkio`: each particle frame becomes
//! `particles_K.vtu` (vertex cells; point data `radius`, `velocity`, `speed`,
//! `displacement` since the blow started, `id`), with the chamber walls and, once there is
//! one, the rod as cylinder surfaces in `walls_K.vtu` and `rod_K.vtu`, all listed by sim
//! time in the collection `run.pvd` as parts 0, 1 and 2 (blocks named by [`PARTS`]), so
//! that ParaView opens a run as one time series. [`VtkSink::event`] only hands frames to a writer thread over a short bounded
//! channel (memory stays bounded when the disk is slower than the run); every file is
//! written under a temporary name and renamed, and the collection is rewritten the same
//! way, so an interrupted run leaves a valid collection listing complete files only, and
//! [`VtkSink::finish`] (or drop, e.g. after Ctrl-C) leaves one listing every file written.

use crate::model::preset::Record;
use crate::protocol::events::{
    EventSink, Geometry, SimEvent, Snapshot, SnapshotRequest, WallOutline,
};
use std::fmt::Write as _;
use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use vtkio::model::{
    Attribute, Attributes, ByteOrder, CellType, Cells, DataSet, IOBuffer, UnstructuredGridPiece,
    Version, VertexNumbers, Vtk,
};

/// The collection file in the output folder.
pub const COLLECTION: &str = "run.pvd";
/// Parts of each timestep in the collection, in `part` order. A part with no cells (the
/// rod before installation, an empty subset) is left out of its timestep: VTK refuses a
/// grid without cells as vtkio writes it (no `NumberOfCells`). The rod comes last, so its
/// arrival shifts no other block.
pub const PARTS: [&str; 3] = ["particles", "walls", "rod"];

/// Facets around a cylinder.
const SEGMENTS: usize = 64;
/// Frames queued for the writer before the run waits for it.
const QUEUE: usize = 2;
/// Rewrites of the collection during a run are at least this far apart: each rewrite
/// costs the whole listing, so one per frame would grow as the square of the frames.
const COLLECTION_EVERY: Duration = Duration::from_secs(1);

/// A folder that cannot take the files.
#[derive(Debug, thiserror::Error)]
pub enum VtkError {
    #[error("the ParaView folder '{0}' is not empty (give a new or empty folder)")]
    NotEmpty(PathBuf),
    #[error("cannot write the ParaView folder '{path}': {source}")]
    Unwritable {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("ParaView writer: {0}")]
    Close(String),
    #[error("frame at sim time {0} s is not after the previous one; skipped")]
    OutOfOrder(f64),
    #[error("{file}: {source}")]
    Frame {
        file: String,
        #[source]
        source: io::Error,
    },
}

/// Make `dir` ready for a run's files: create it if absent; refuse it if it holds anything
/// or cannot be written (checked by writing and removing a file in it).
pub fn check_dir(dir: &Path) -> Result<(), VtkError> {
    let unwritable = |source| VtkError::Unwritable {
        path: dir.to_path_buf(),
        source,
    };
    match fs::read_dir(dir) {
        Ok(mut entries) => {
            if entries.next().is_some() {
                return Err(VtkError::NotEmpty(dir.to_path_buf()));
            }
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            fs::create_dir_all(dir).map_err(unwritable)?
        }
        Err(e) => return Err(unwritable(e)),
    }
    let probe = dir.join(".spt-vcc-probe");
    fs::write(&probe, b"").map_err(unwritable)?;
    fs::remove_file(&probe).map_err(unwritable)
}

/// The first `base/run-N` (N = 1, 2, …) that does not exist: a folder per run when one
/// choice of folder serves many runs (the TUI).
pub fn next_run_dir(base: &Path) -> PathBuf {
    (1u64..)
        .map(|n| base.join(format!("run-{n}")))
        .find(|d| !d.exists())
        .unwrap_or_else(|| base.join("run"))
}

/// What the writer thread did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VtkStats {
    /// Frames written (each as its files) and listed in the collection.
    pub frames: u64,
    /// Frames not written: a failed write, or a sim time not after the previous frame's
    /// (a collection's timesteps must increase).
    pub skipped: u64,
    pub first_error: Option<String>,
}

/// The ParaView sink. Create it only when asked for: no sink, no frames built for it.
pub struct VtkSink {
    sender: Option<SyncSender<Arc<Snapshot>>>,
    thread: Option<JoinHandle<VtkStats>>,
    request: SnapshotRequest,
}

impl VtkSink {
    /// Write into `dir` (see [`check_dir`]), frames as the `[record]` section sets, with
    /// velocity and displacement vectors.
    pub fn create(dir: impl AsRef<Path>, record: &Record) -> Result<Self, VtkError> {
        let dir = dir.as_ref().to_path_buf();
        check_dir(&dir)?;
        let mut writer = Writer {
            dir: dir.clone(),
            steps: Vec::new(),
            last_listed: None,
            stats: VtkStats::default(),
        };
        // An empty collection first: a run stopped before its first frame still leaves one.
        writer
            .write_collection()
            .map_err(|source| VtkError::Unwritable {
                path: dir.clone(),
                source,
            })?;
        let (sender, receiver) = mpsc::sync_channel(QUEUE);
        let thread = std::thread::Builder::new()
            .name("vtk-writer".into())
            .spawn(move || writer.run(receiver))
            .map_err(|source| VtkError::Unwritable { path: dir, source })?;
        Ok(VtkSink {
            sender: Some(sender),
            thread: Some(thread),
            request: SnapshotRequest {
                vectors: true,
                ..crate::sinks::record::frame_request(record)
            },
        })
    }

    /// Write what is queued, list it in the collection and stop the writer.
    pub fn finish(mut self) -> Result<VtkStats, VtkError> {
        self.close()
    }

    fn close(&mut self) -> Result<VtkStats, VtkError> {
        self.sender = None;
        match self.thread.take() {
            Some(handle) => handle
                .join()
                .map_err(|_| VtkError::Close("the writer thread panicked".into())),
            None => Err(VtkError::Close("no writer thread".into())),
        }
    }
}

impl Drop for VtkSink {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.close();
        }
    }
}

impl EventSink for VtkSink {
    fn event(&mut self, event: &SimEvent) {
        if let (SimEvent::Snapshot(frame), Some(sender)) = (event, &self.sender) {
            // A gone writer only loses the files, never the run.
            if sender.send(frame.clone()).is_err() {
                self.sender = None;
            }
        }
    }

    fn frames(&self) -> Option<SnapshotRequest> {
        Some(self.request)
    }
}

/// One timestep of the collection: its sim time and its files by index in [`PARTS`].
struct Step {
    time: f64,
    files: Vec<(usize, String)>,
}

struct Writer {
    dir: PathBuf,
    steps: Vec<Step>,
    /// When the collection was last rewritten, and how many steps it listed.
    last_listed: Option<(Instant, usize)>,
    stats: VtkStats,
}

impl Writer {
    fn run(mut self, frames: Receiver<Arc<Snapshot>>) -> VtkStats {
        while let Ok(frame) = frames.recv() {
            if let Err(e) = self.frame(&frame) {
                self.fail(e.to_string());
            }
            let due = self
                .last_listed
                .is_none_or(|(at, _)| at.elapsed() >= COLLECTION_EVERY);
            if due {
                if let Err(e) = self.write_collection() {
                    self.fail(e.to_string());
                }
            }
        }
        if self.last_listed.is_none_or(|(_, n)| n != self.steps.len()) {
            if let Err(e) = self.write_collection() {
                self.fail(e.to_string());
            }
        }
        self.stats
    }

    fn fail(&mut self, e: String) {
        if self.stats.first_error.is_none() {
            // Said once, where the run's progress goes: the run itself goes on.
            eprintln!("ParaView files in {}: {e}", self.dir.display());
            self.stats.first_error = Some(e);
        }
    }

    fn frame(&mut self, f: &Snapshot) -> Result<(), VtkError> {
        if self.steps.last().is_some_and(|s| f.sim_time <= s.time) {
            self.stats.skipped += 1;
            return Err(VtkError::OutOfOrder(f.sim_time));
        }
        let k = self.stats.frames;
        let grids = [particles(f), walls(&f.geometry), rod(&f.geometry)];
        let mut files = Vec::new();
        for (part, grid) in grids.into_iter().enumerate() {
            if grid.cells.types.is_empty() {
                continue;
            }
            let name = format!("{}_{k:06}.vtu", PARTS[part]);
            if let Err(source) = self.write_vtu(&name, grid) {
                self.stats.skipped += 1;
                return Err(VtkError::Frame { file: name, source });
            }
            files.push((part, name));
        }
        self.steps.push(Step {
            time: f.sim_time,
            files,
        });
        self.stats.frames += 1;
        Ok(())
    }

    fn write_vtu(&self, name: &str, piece: UnstructuredGridPiece) -> io::Result<()> {
        let vtk = Vtk {
            version: Version::new((1, 0)),
            title: String::new(),
            byte_order: ByteOrder::LittleEndian,
            data: DataSet::inline(piece),
            file_path: None,
        };
        self.atomically(name, |w| {
            vtk.write_xml(w)
                .map_err(|e| io::Error::other(e.to_string()))
        })
    }

    /// The collection of every step written so far.
    fn write_collection(&mut self) -> io::Result<()> {
        let mut s = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for step in &self.steps {
            for (part, file) in &step.files {
                // `{}` prints an f64 that reads back to itself: the times stay distinct.
                let _ = writeln!(
                    s,
                    "    <DataSet timestep=\"{}\" group=\"\" part=\"{part}\" name=\"{}\" file=\"{file}\"/>",
                    step.time, PARTS[*part]
                );
            }
        }
        s += "  </Collection>\n</VTKFile>\n";
        self.atomically(COLLECTION, |w| w.write_all(s.as_bytes()))?;
        self.last_listed = Some((Instant::now(), self.steps.len()));
        Ok(())
    }

    /// Write `name` in the folder through a temporary file and a rename, so that the name
    /// only ever holds a complete file. No fsync: this guards against the run being
    /// interrupted, not the machine.
    fn atomically(
        &self,
        name: &str,
        write: impl FnOnce(&mut BufWriter<fs::File>) -> io::Result<()>,
    ) -> io::Result<()> {
        let tmp = self.dir.join(format!(".{name}.part"));
        let mut w = BufWriter::new(fs::File::create(&tmp)?);
        write(&mut w)?;
        w.into_inner().map_err(|e| e.into_error())?;
        fs::rename(&tmp, self.dir.join(name))
    }
}

fn flat(v: &[[f32; 3]]) -> Vec<f32> {
    v.iter().flatten().copied().collect()
}

/// The particles as points with one vertex cell each (what ParaView's surface and glyph
/// representations draw).
fn particles(f: &Snapshot) -> UnstructuredGridPiece {
    let n = f.positions.len();
    let mut point = vec![Attribute::scalars("radius", 1).with_data(f.radii.to_vec())];
    if let Some(v) = &f.velocities {
        point.push(Attribute::vectors("velocity").with_data(flat(v)));
        let speed: Vec<f32> = v
            .iter()
            .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
            .collect();
        point.push(Attribute::scalars("speed", 1).with_data(speed));
    }
    if let Some(d) = &f.displacements {
        point.push(Attribute::vectors("displacement").with_data(flat(d)));
    }
    point.push(Attribute::scalars("id", 1).with_data(f.ids.to_vec()));
    UnstructuredGridPiece {
        points: IOBuffer::from(flat(&f.positions)),
        cells: Cells {
            cell_verts: VertexNumbers::XML {
                connectivity: (0..n as u64).collect(),
                offsets: (1..=n as u64).collect(),
            },
            types: vec![CellType::Vertex; n],
        },
        data: Attributes {
            point,
            cell: Vec::new(),
        },
    }
}

/// Surfaces made of rings of [`SEGMENTS`] points around the z axis.
#[derive(Default)]
struct Surface {
    points: Vec<f64>,
    connectivity: Vec<u64>,
    offsets: Vec<u64>,
    types: Vec<CellType>,
    /// Which surface each cell is on.
    labels: Vec<u8>,
}

impl Surface {
    /// A ring at height `z`; returns the index of its first point.
    fn ring(&mut self, radius: f64, z: f64) -> u64 {
        let first = (self.points.len() / 3) as u64;
        for i in 0..SEGMENTS {
            let a = std::f64::consts::TAU * i as f64 / SEGMENTS as f64;
            self.points.extend([radius * a.cos(), radius * a.sin(), z]);
        }
        first
    }

    fn cell(&mut self, kind: CellType, points: impl IntoIterator<Item = u64>, label: u8) {
        self.connectivity.extend(points);
        self.offsets.push(self.connectivity.len() as u64);
        self.types.push(kind);
        self.labels.push(label);
    }

    /// Quads joining two rings (a cylinder's side or an annulus).
    fn band(&mut self, a: u64, b: u64, label: u8) {
        let n = SEGMENTS as u64;
        for i in 0..n {
            let j = (i + 1) % n;
            self.cell(CellType::Quad, [a + i, a + j, b + j, b + i], label);
        }
    }

    /// A disk filling a ring.
    fn disk(&mut self, ring: u64, label: u8) {
        self.cell(CellType::Polygon, ring..ring + SEGMENTS as u64, label);
    }

    fn piece(self, label: &str) -> UnstructuredGridPiece {
        UnstructuredGridPiece {
            points: IOBuffer::from(self.points),
            cells: Cells {
                cell_verts: VertexNumbers::XML {
                    connectivity: self.connectivity,
                    offsets: self.offsets,
                },
                types: self.types,
            },
            data: Attributes {
                point: Vec::new(),
                cell: vec![Attribute::scalars(label, 1).with_data(self.labels)],
            },
        }
    }
}

/// Top of the rod as drawn: the same reach above the top wall as the rerun view (the
/// whole rod, ~10 m, would dwarf the chamber).
fn rod_top(g: &Geometry) -> f64 {
    g.z_top() + 0.4 * (g.z_top() - g.z_bottom())
}

/// The rod's side and tip (nothing before the rod is placed); its lowest points are at
/// the tip height.
fn rod(g: &Geometry) -> UnstructuredGridPiece {
    let mut s = Surface::default();
    if let Some((tip, radius)) = g.rod {
        let bottom = s.ring(radius, tip);
        let top = s.ring(radius, rod_top(g).max(tip));
        s.band(bottom, top, 0);
        s.disk(bottom, 1);
    }
    s.piece("surface")
}

/// Every wall, each cell labelled by its wall's place in the geometry's list (a run's is
/// the world's order: bottom 0, top 1 with the rod's hole once there is a rod, lateral 2).
fn walls(g: &Geometry) -> UnstructuredGridPiece {
    let mut s = Surface::default();
    // Disks go after every band: meshio's VTU reader fails on a file whose first cell is a
    // polygon (its offsets are cast to float there).
    let mut disks = Vec::new();
    for (label, wall) in g.walls.iter().enumerate() {
        let label = u8::try_from(label).unwrap_or(u8::MAX);
        match *wall {
            WallOutline::Tube {
                radius,
                z_bottom,
                z_top,
            } => {
                let bottom = s.ring(radius, z_bottom);
                let top = s.ring(radius, z_top);
                s.band(bottom, top, label);
            }
            WallOutline::Plate { z, radius, hole } => {
                let outer = s.ring(radius, z);
                if hole > 0.0 {
                    let inner = s.ring(hole, z);
                    s.band(outer, inner, label);
                } else {
                    disks.push((outer, label));
                }
            }
        }
    }
    for (ring, label) in disks {
        s.disk(ring, label);
    }
    s.piece("wall")
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn geometry(rod: Option<(f64, f64)>) -> Geometry {
        Geometry::chamber(0.1, 0.0, 0.2, rod.map_or(0.0, |r| r.1), rod)
    }

    #[test]
    fn rod_reaches_down_to_its_tip_and_is_empty_without_a_rod() {
        let r = rod(&geometry(Some((0.15, 0.0254))));
        let p: Vec<f64> = r.points.cast_into().unwrap();
        let lowest = p.chunks(3).map(|c| c[2]).fold(f64::INFINITY, f64::min);
        assert_eq!(lowest, 0.15);
        assert_eq!(r.cells.types.len(), SEGMENTS + 1);
        assert!(rod(&geometry(None)).cells.types.is_empty());
    }

    #[test]
    fn walls_have_side_bottom_and_top() {
        let open = walls(&geometry(Some((0.15, 0.0254))));
        assert_eq!(open.cells.types.len(), 2 * SEGMENTS + 1);
        let closed = walls(&geometry(None));
        assert_eq!(closed.cells.types.len(), SEGMENTS + 2);
        // A polygon first would make the file unreadable to meshio.
        assert_eq!(closed.cells.types[0], CellType::Quad);
    }

    #[test]
    fn a_full_folder_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        fs::write(dir.path().join("x"), b"").unwrap();
        let e = check_dir(dir.path()).unwrap_err().to_string();
        assert!(e.contains(&dir.path().display().to_string()), "{e}");
        let new = dir.path().join("a/b");
        check_dir(&new).unwrap();
        assert!(new.is_dir() && fs::read_dir(&new).unwrap().next().is_none());
    }

    #[test]
    fn run_folders_count_up() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(next_run_dir(dir.path()), dir.path().join("run-1"));
        fs::create_dir(dir.path().join("run-1")).unwrap();
        assert_eq!(next_run_dir(dir.path()), dir.path().join("run-2"));
    }
}
