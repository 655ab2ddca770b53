//! Release positions: random, non-overlapping positions and orientations inside the container.
//!
//! Random sequential addition, layer by layer: particles are taken in a random order; each is
//! tried at random (x, y) with its bottom on the current release level, and accepted only if its
//! bounding sphere clears every sphere already placed and the walls. When a level is full, the
//! level rises. Bounding spheres contain the whole particle in any orientation, so no spawn can
//! overlap, whatever orientation is drawn.

use crate::{key_rng, Container, PileError};
use ballast_core::SeedKey;
use std::collections::HashMap;

/// What the release needs to know of a particle.
pub(crate) struct Spec {
    /// Shape id (unused here beyond bookkeeping).
    #[allow(dead_code)]
    pub shape: u32,
    /// Scale, m.
    #[allow(dead_code)]
    pub scale: f64,
    /// Bounding-sphere radius about the mesh origin, m.
    pub radius: f64,
}

/// Gap kept between bounding spheres and to the walls, m.
const MARGIN: f64 = 0.0005;
/// Random positions tried on one level before it rises.
const TRIES: usize = 40;

/// Uniform-grid spatial hash of placed spheres.
struct Hash {
    cell: f64,
    map: HashMap<(i64, i64, i64), Vec<usize>>,
}

impl Hash {
    fn key(&self, p: [f64; 3]) -> (i64, i64, i64) {
        (
            (p[0] / self.cell).floor() as i64,
            (p[1] / self.cell).floor() as i64,
            (p[2] / self.cell).floor() as i64,
        )
    }
}

/// Spawn pose of every particle (same order as `specs`): translation and rotation [x, y, z, w].
pub(crate) fn place_spheres(
    radii: &[f64],
    container: &Container,
    floor: &dyn Fn(f64, f64, f64) -> f64,
    key: SeedKey,
    stage: &'static str,
) -> Result<Vec<[f64; 3]>, PileError> {
    // A gradation with nothing between the fines and the coarse part (e.g. arema24, no
    // fines at all) has no small particles to release.
    if radii.is_empty() {
        return Ok(Vec::new());
    }
    let full = |reason: String| PileError::ContainerFull {
        width: container.width,
        depth: container.depth,
        wall_height: container.wall_height,
        what: format!("{} particles", radii.len()),
        reason,
    };
    let (hx, hy) = (container.width / 2.0, container.depth / 2.0);
    let rmax = radii.iter().cloned().fold(0.0, f64::max) + MARGIN;
    if 2.0 * rmax > container.width.min(container.depth) {
        return Err(full(format!(
            "the largest particle ({:.1} mm across its bounding sphere) is wider than the floor",
            2000.0 * rmax
        )));
    }
    // Quick bound before any search: bounding cubes cannot take more than the container.
    let cubes: f64 = radii.iter().map(|r| (2.0 * (r + MARGIN)).powi(3)).sum();
    let capacity = container.area() * container.wall_height;
    if cubes > capacity {
        return Err(full(format!(
            "their bounding cubes need {cubes:.3} m^3, the container holds {capacity:.3} m^3"
        )));
    }
    let mut order: Vec<usize> = (0..radii.len()).collect();
    let mut rng = key_rng(key, stage, 0);
    rng.shuffle(&mut order);
    let mut median: Vec<f64> = radii.to_vec();
    median.sort_by(f64::total_cmp);
    let level_step = 0.5 * median[median.len() / 2];

    let mut hash = Hash {
        cell: 2.0 * rmax,
        map: HashMap::new(),
    };
    let mut pos = vec![[0.0; 3]; radii.len()];
    let mut placed: Vec<(usize, [f64; 3], f64)> = Vec::with_capacity(radii.len());
    let mut level = 0.0f64;
    for &i in &order {
        let r = radii[i] + MARGIN;
        loop {
            if level + 2.0 * r > container.wall_height {
                return Err(full(format!(
                    "{} of them could not be released below the top of the walls",
                    radii.len() - placed.len()
                )));
            }
            let mut found = None;
            for _ in 0..TRIES {
                let x = rng.range(-hx + r, hx - r);
                let y = rng.range(-hy + r, hy - r);
                let z = floor(x, y, r).max(level) + r + rng.range(0.0, 0.25 * r);
                let p = [x, y, z];
                if clear(&hash, &placed, p, r) {
                    found = Some(p);
                    break;
                }
            }
            if let Some(p) = found {
                pos[i] = p;
                let k = hash.key(p);
                hash.map.entry(k).or_default().push(placed.len());
                placed.push((i, p, r));
                break;
            }
            level += level_step;
        }
    }
    Ok(pos)
}

fn clear(hash: &Hash, placed: &[(usize, [f64; 3], f64)], p: [f64; 3], r: f64) -> bool {
    let k = hash.key(p);
    for dx in -1..=1 {
        for dy in -1..=1 {
            for dz in -1..=1 {
                if let Some(list) = hash.map.get(&(k.0 + dx, k.1 + dy, k.2 + dz)) {
                    for &j in list {
                        let (_, q, rq) = placed[j];
                        let d2 =
                            (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
                        if d2 < (r + rq).powi(2) {
                            return false;
                        }
                    }
                }
            }
        }
    }
    true
}

/// Release poses of the coarse particles: positions from [`place_spheres`] above `floor_z` (0
/// on the bare floor, the terrain's peak over a terrain), orientations uniformly random.
pub(crate) fn release(
    specs: &[Spec],
    container: &Container,
    floor_z: f64,
    key: SeedKey,
) -> Result<Vec<crate::physics::PoseF64>, PileError> {
    let radii: Vec<f64> = specs.iter().map(|s| s.radius).collect();
    let pos = place_spheres(&radii, container, &|_, _, _| floor_z, key, "release")?;
    Ok(pos
        .into_iter()
        .enumerate()
        .map(|(i, p)| (p, key_rng(key, "release-rotation", i as u64).rotation()))
        .collect())
}
