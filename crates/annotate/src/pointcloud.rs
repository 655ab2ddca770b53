//! Fused point clouds: the depth passes of several views unprojected with their camera
//! parameters into one cloud, each point with colour, the exact surface normal of the normal
//! pass and the particle id (0 = fines or floor), downsampled deterministically and written as
//! binary PLY.

use std::io::Write;
use std::path::Path;

use ballast_mesh::vec3::{dot, norm, sub};
use ballast_render::camera::{Camera, Projection};

use crate::{check_len, write_err, AnnotateError};

/// One view's passes, all `camera.width x camera.height`, row-major.
pub struct ViewPasses<'a> {
    /// The camera that rendered them.
    pub camera: &'a Camera,
    /// Camera-space depth in metres; non-finite or <= 0 where the ray hit nothing.
    pub depth: &'a [f32],
    /// Particle id of the first hit (0 = fines, floor or nothing).
    pub ids: &'a [u32],
    /// World geometric normal of the first hit (zero where nothing was hit).
    pub normals: &'a [[f32; 3]],
    /// 8-bit sRGB colour, 3 bytes per pixel.
    pub rgb: &'a [u8],
}

/// One point of the cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// World position, metres.
    pub xyz: [f32; 3],
    /// sRGB colour.
    pub rgb: [u8; 3],
    /// Unit normal facing the camera that saw the point.
    pub normal: [f32; 3],
    /// Particle id, 0 for fines or floor.
    pub particle_id: i32,
}

fn unproject(cam: &Camera, u: f64, v: f64, z: f64) -> [f64; 3] {
    let (xc, yc) = match cam.projection {
        Projection::Pinhole => ((u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z),
        Projection::Orthographic => ((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy),
    };
    let c = [
        xc - cam.translation[0],
        yc - cam.translation[1],
        z - cam.translation[2],
    ];
    let r = &cam.rotation;
    // World = R^T (Xc - t).
    [
        r[0][0] * c[0] + r[1][0] * c[1] + r[2][0] * c[2],
        r[0][1] * c[0] + r[1][1] * c[1] + r[2][1] * c[2],
        r[0][2] * c[0] + r[1][2] * c[1] + r[2][2] * c[2],
    ]
}

/// Unprojects every valid pixel of one view, each with the normal pass's normal turned to face
/// the camera (the view direction where the pass has none).
pub fn view_points(view: &ViewPasses<'_>) -> Result<Vec<Point>, AnnotateError> {
    let cam = view.camera;
    let (w, h) = (cam.width, cam.height);
    check_len("depth pass", view.depth.len(), w, h)?;
    check_len("id pass", view.ids.len(), w, h)?;
    check_len("normal pass", view.normals.len(), w, h)?;
    check_len("rgb pixels", view.rgb.len() / 3, w, h)?;
    let eye = cam.position();
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let z = view.depth[i];
            if !(z.is_finite() && z > 0.0) {
                continue;
            }
            let p = unproject(cam, x as f64, y as f64, z as f64);
            let to_cam = match cam.projection {
                Projection::Pinhole => sub([eye.x, eye.y, eye.z], p),
                Projection::Orthographic => {
                    let f = cam.forward();
                    [-f.x, -f.y, -f.z]
                }
            };
            let m = view.normals[i].map(f64::from);
            let len = norm(m);
            let mut n = if len > 0.0 && len.is_finite() {
                m.map(|c| c / len)
            } else {
                let l = norm(to_cam);
                to_cam.map(|c| c / l)
            };
            if dot(n, to_cam) < 0.0 {
                n = n.map(|c| -c);
            }
            out.push(Point {
                xyz: p.map(|c| c as f32),
                rgb: [view.rgb[3 * i], view.rgb[3 * i + 1], view.rgb[3 * i + 2]],
                normal: n.map(|c| c as f32),
                particle_id: view.ids[i] as i32,
            });
        }
    }
    Ok(out)
}

/// SplitMix64: a cheap, well-mixed hash for the deterministic subsample.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Which points of the views a fused cloud keeps.
#[derive(Clone, Copy, Default)]
pub struct Keep<'a> {
    /// Half sides x, y of a rectangle centred on the origin, metres: only points over it are
    /// kept. Oblique views also see the floor far outside the sample, which would otherwise
    /// take most of the point budget.
    pub footprint: Option<[f32; 2]>,
    /// The height of an opaque surface (the fines) at world (x, y), `None` off it: points more
    /// than [`BELOW_SURFACE_M`] under it are left out. An oblique ray that enters the sample
    /// through its open side passes under the one-sided fines sheet and hits the floor or a
    /// stone's buried face, which no camera could see through real fines.
    pub surface: Option<&'a dyn Fn(f64, f64) -> Option<f64>>,
}

/// How far under [`Keep::surface`] a point may lie and still count as on it, metres: points of
/// the surface itself unproject onto it within about a micrometre, and the floor the renderer
/// puts under the fines lies 0.1 mm below their lowest level.
pub const BELOW_SURFACE_M: f64 = 2e-5;

/// Fuses views and keeps at most `target` of the points that `keep` admits: a uniform random
/// subset whose choice depends only on `seed` and each point's (view, order), so the result is
/// independent of threads.
pub fn fuse(
    views: &[ViewPasses<'_>],
    target: usize,
    seed: u64,
    keep: Keep<'_>,
) -> Result<Vec<Point>, AnnotateError> {
    let inside = |p: &Point| {
        let over = keep
            .footprint
            .is_none_or(|[hx, hy]| p.xyz[0].abs() <= hx && p.xyz[1].abs() <= hy);
        let [x, y, z] = p.xyz.map(f64::from);
        over && keep
            .surface
            .and_then(|s| s(x, y))
            .is_none_or(|h| z >= h - BELOW_SURFACE_M)
    };
    let mut keyed: Vec<(u64, Point)> = Vec::new();
    for (v, view) in views.iter().enumerate() {
        for (k, p) in view_points(view)?.into_iter().enumerate() {
            if inside(&p) {
                keyed.push((mix(seed ^ mix(((v as u64) << 40) | k as u64)), p));
            }
        }
    }
    if keyed.len() > target {
        keyed.select_nth_unstable_by_key(target, |e| e.0);
        keyed.truncate(target);
    }
    // A stable order that does not depend on the thread count: the hash keys are unique per
    // point, so views and pixels come interleaved.
    keyed.sort_unstable_by_key(|e| e.0);
    Ok(keyed.into_iter().map(|e| e.1).collect())
}

/// Writes points as binary little-endian PLY with the ten properties
/// `x y z` (float), `red green blue` (uchar), `nx ny nz` (float), `particle_id` (int).
///
/// Written by hand: the layout is fixed, and a generic PLY writer's per-property maps would cost
/// far more than the few lines here for three million points.
pub fn write_ply(path: &Path, points: &[Point]) -> Result<(), AnnotateError> {
    let f = std::fs::File::create(path).map_err(|e| write_err(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    let header = ply_header(points.len());
    let mut buf = Vec::with_capacity(header.len() + points.len() * PLY_POINT_BYTES);
    buf.extend_from_slice(header.as_bytes());
    for p in points {
        for c in p.xyz {
            buf.extend_from_slice(&c.to_le_bytes());
        }
        buf.extend_from_slice(&p.rgb);
        for c in p.normal {
            buf.extend_from_slice(&c.to_le_bytes());
        }
        buf.extend_from_slice(&p.particle_id.to_le_bytes());
    }
    w.write_all(&buf)
        .and_then(|_| w.flush())
        .map_err(|e| write_err(path, e))
}

/// The header [`write_ply`] writes before `count` points.
fn ply_header(count: usize) -> String {
    format!(
        "ply\nformat binary_little_endian 1.0\ncomment ballast-synth fused point cloud; metres, z up\n\
         element vertex {count}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         property int particle_id\nend_header\n"
    )
}

/// Bytes per point in [`write_ply`]'s body.
const PLY_POINT_BYTES: usize = 31;

/// Reads a cloud written by [`write_ply`] (its exact header and layout; other PLY files are
/// refused with the reason). A reader of files that may come from elsewhere: the point count
/// is checked against the file's length before anything is allocated.
pub fn read_ply(path: &Path) -> Result<Vec<Point>, AnnotateError> {
    let bytes = std::fs::read(path).map_err(|e| write_err(path, e))?;
    let end = b"end_header\n";
    let head_len = bytes
        .windows(end.len())
        .take(4096)
        .position(|w| w == end)
        .map(|p| p + end.len())
        .ok_or_else(|| {
            write_err(
                path,
                "not a PLY file with an end_header line in its first 4 KiB",
            )
        })?;
    let head = std::str::from_utf8(&bytes[..head_len])
        .map_err(|_| write_err(path, "PLY header is not text"))?;
    let count: usize = head
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.trim().parse().ok())
        .ok_or_else(|| write_err(path, "PLY header has no `element vertex N` line"))?;
    if head != ply_header(count) {
        return Err(write_err(
            path,
            "not a ballast-synth point cloud (expected binary little-endian x y z red green blue nx ny nz particle_id)",
        ));
    }
    let body = &bytes[head_len..];
    if count.checked_mul(PLY_POINT_BYTES) != Some(body.len()) {
        return Err(write_err(
            path,
            format!(
                "header says {count} points ({} bytes) but the body has {} bytes",
                count.saturating_mul(PLY_POINT_BYTES),
                body.len()
            ),
        ));
    }
    let f32_at = |b: &[u8], i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    Ok(body
        .chunks_exact(PLY_POINT_BYTES)
        .map(|b| Point {
            xyz: [f32_at(b, 0), f32_at(b, 4), f32_at(b, 8)],
            rgb: [b[12], b[13], b[14]],
            normal: [f32_at(b, 15), f32_at(b, 19), f32_at(b, 23)],
            particle_id: i32::from_le_bytes([b[27], b[28], b[29], b[30]]),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_cloud_reads_back_exactly_and_a_truncated_one_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("c.ply");
        let pts: Vec<Point> = (0..5)
            .map(|i| Point {
                xyz: [i as f32 * 0.1, -0.25, 1e-3 * i as f32],
                rgb: [i as u8, 200, 255 - i as u8],
                normal: [0.0, 0.6, 0.8],
                particle_id: i - 1,
            })
            .collect();
        write_ply(&p, &pts).unwrap();
        let back = read_ply(&p).unwrap();
        assert_eq!(back.len(), 5);
        for (a, b) in pts.iter().zip(&back) {
            assert_eq!(
                (a.xyz, a.rgb, a.normal, a.particle_id),
                (b.xyz, b.rgb, b.normal, b.particle_id)
            );
        }
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
        let e = read_ply(&p).unwrap_err().to_string();
        assert!(e.contains("c.ply") && e.contains("5 points"), "{e}");
    }

    #[test]
    fn a_flat_floor_unprojects_onto_z0_with_upward_normals() {
        let cam = Camera::look_at(
            Projection::Pinhole,
            (32, 24),
            (40.0, 40.0),
            [0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
        );
        // Depth of z = 0 from the camera at height 1: the camera z axis is straight down.
        let mut depth = vec![0f32; 32 * 24];
        for (i, d) in depth.iter_mut().enumerate() {
            let _ = i;
            *d = 1.0;
        }
        let ids = vec![0u32; 32 * 24];
        let rgb = vec![128u8; 32 * 24 * 3];
        // The pass's normals face away from the camera here: the cloud turns them to face it.
        let normals = vec![[0.0f32, 0.0, -1.0]; 32 * 24];
        let pts = view_points(&ViewPasses {
            camera: &cam,
            depth: &depth,
            ids: &ids,
            normals: &normals,
            rgb: &rgb,
        })
        .unwrap();
        assert_eq!(pts.len(), 32 * 24);
        for p in &pts {
            assert!(p.xyz[2].abs() < 1e-6, "{:?}", p.xyz);
            assert!(p.normal[2] > 0.999, "{:?}", p.normal);
            let (u, v, _) = cam.project([p.xyz[0] as f64, p.xyz[1] as f64, p.xyz[2] as f64]);
            assert!(
                u.fract().abs() < 1e-4 || (1.0 - u.fract()).abs() < 1e-4,
                "{u}"
            );
            let _ = v;
        }
        let view = [ViewPasses {
            camera: &cam,
            depth: &depth,
            ids: &ids,
            normals: &normals,
            rgb: &rgb,
        }];
        let fused = fuse(&view, 100, 7, Keep::default()).unwrap();
        assert_eq!(fused.len(), 100);
        assert_eq!(fused, fuse(&view, 100, 7, Keep::default()).unwrap());
        // A footprint keeps the points over it only.
        let all = fuse(&view, usize::MAX, 7, Keep::default()).unwrap();
        let half = [0.25f32, 0.1];
        let over = |p: &&Point| p.xyz[0].abs() <= half[0] && p.xyz[1].abs() <= half[1];
        let footprint = Keep {
            footprint: Some(half),
            ..Keep::default()
        };
        let cropped = fuse(&view, usize::MAX, 7, footprint).unwrap();
        let want: Vec<&Point> = all.iter().filter(over).collect();
        assert!(!want.is_empty() && want.len() < all.len());
        assert_eq!(cropped.iter().collect::<Vec<_>>(), want);
        // Under a surface that covers x > 0 at 1 mm, the floor there is hidden; where the
        // surface lies at the floor's own height (x <= 0), the floor is its surface and stays.
        let surface = |x: f64, _y: f64| Some(if x > 0.0 { 1e-3 } else { 1e-5 });
        let clipped = fuse(
            &view,
            usize::MAX,
            7,
            Keep {
                surface: Some(&surface),
                ..Keep::default()
            },
        )
        .unwrap();
        let want: Vec<&Point> = all.iter().filter(|p| p.xyz[0] <= 0.0).collect();
        assert!(!want.is_empty() && want.len() < all.len());
        assert_eq!(clipped.iter().collect::<Vec<_>>(), want);
    }

    #[test]
    fn ply_has_the_ten_properties_and_the_right_size() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.ply");
        let pts = vec![
            Point {
                xyz: [1.0, 2.0, 3.0],
                rgb: [1, 2, 3],
                normal: [0.0, 0.0, 1.0],
                particle_id: 7
            };
            5
        ];
        write_ply(&p, &pts).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        let end = text.find("end_header\n").unwrap() + "end_header\n".len();
        assert_eq!(text[..end].matches("property").count(), 10);
        assert_eq!(bytes.len() - end, 5 * 31);
        assert_eq!(&bytes[bytes.len() - 4..], &7i32.to_le_bytes());
    }
}
