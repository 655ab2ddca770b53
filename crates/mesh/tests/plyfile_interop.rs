//! Our binary PLY and STL files read by other tools: Python's `plyfile` reads the PLY with the
//! same vertices and faces; our reader reads a PLY that `plyfile` wrote (float32, int32
//! lists, big-endian).

use std::path::PathBuf;
use std::process::Command;

use ballast_core::Unit;
use ballast_mesh::TriMesh;

fn python() -> Option<PathBuf> {
    ballast_core::interop::python("plyfile interop")
}

fn octahedron() -> TriMesh {
    TriMesh::new(
        vec![
            [1.5, 0.0, 0.0],
            [-1.5, 0.0, 0.0],
            [0.0, 1.25, 0.0],
            [0.0, -1.25, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ],
        vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ],
    )
}

const SCRIPT: &str = r#"
import sys, numpy as np
from plyfile import PlyData, PlyElement
ours, theirs = sys.argv[1], sys.argv[2]
d = PlyData.read(ours)
v = d['vertex']; f = d['face']
assert d.text is False and d.byte_order == '<', (d.text, d.byte_order)
print(len(v), len(f), float(np.sum(v['x'] ** 2 + v['y'] ** 2 + v['z'] ** 2)),
      ' '.join(str(int(i)) for row in f['vertex_indices'] for i in row))
verts = np.array([(1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0), (0, 0, 0)],
                 dtype=[('x', 'f4'), ('y', 'f4'), ('z', 'f4')])
faces = np.array([([0, 1, 2],), ([0, 3, 1],), ([0, 2, 3],), ([1, 3, 2],)],
                 dtype=[('vertex_indices', 'i4', (3,))])
PlyData([PlyElement.describe(verts, 'vertex'), PlyElement.describe(faces, 'face')],
        text=False, byte_order='>').write(theirs)
"#;

#[test]
fn plyfile_reads_our_binary_ply_and_we_read_plyfiles_big_endian_ply() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let ours = dir.path().join("ours.ply");
    let theirs = dir.path().join("theirs.ply");
    ballast_mesh::write(&ours, &octahedron(), Some(Unit::M)).unwrap();
    let out = Command::new(&py)
        .arg("-c")
        .arg(SCRIPT)
        .arg(&ours)
        .arg(&theirs)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let mut it = text.split_whitespace();
    assert_eq!(it.next(), Some("6"));
    assert_eq!(it.next(), Some("8"));
    let sq: f64 = it.next().unwrap().parse().unwrap();
    assert!((sq - (2.0 * 2.25 + 2.0 * 1.5625 + 2.0)).abs() < 1e-12);
    let idx: Vec<u32> = it.map(|s| s.parse().unwrap()).collect();
    let want: Vec<u32> = octahedron().triangles.iter().flatten().copied().collect();
    assert_eq!(idx, want);
    let m = ballast_mesh::load(&theirs, Unit::M).unwrap();
    assert_eq!(m.triangles.len(), 4);
    assert!((m.signed_volume() - 1.0 / 6.0).abs() < 1e-7);
}
