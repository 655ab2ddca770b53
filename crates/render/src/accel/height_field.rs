//! The fines surface as a height field traced directly: a 2-D DDA (Amanatides & Woo 1987) over
//! the grid cells the ray crosses inside the field's height band, testing the same two
//! triangles per cell that a triangulation would give (so hits are identical to a triangle
//! mesh of the grid). Costs 4 bytes per sample instead of ~100 bytes per triangle in a BVH, and
//! rays leaving the surface (every shadow and bounce ray from the fines) test one or two cells
//! instead of descending a BVH.

use glam::Vec3A;
use obvhs::triangle::Triangle;

use crate::scene::HeightField;

/// `x.floor() as i64`, without the libm call that `f32::floor` is on a target without SSE4.1
/// (every ray walks the field, so the call showed in profiles). Equal for every f32: NaN gives 0
/// and out-of-range values saturate either way.
#[inline]
fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    if (t as f32) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// A traceable height field.
#[derive(Debug, Clone)]
pub struct HeightFieldAccel {
    origin: [f32; 2],
    cell: f32,
    nx: usize,
    ny: usize,
    heights: Vec<f32>,
    zmin: f32,
    zmax: f32,
}

impl HeightFieldAccel {
    /// From a scene height field (validated: nx, ny >= 2, finite heights).
    pub fn new(h: &HeightField) -> Self {
        let zmin = h.heights.iter().copied().fold(f32::INFINITY, f32::min);
        let zmax = h.heights.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        HeightFieldAccel {
            origin: h.origin,
            cell: h.cell,
            nx: h.nx as usize,
            ny: h.ny as usize,
            heights: h.heights.clone(),
            zmin,
            zmax,
        }
    }

    /// The grid as plain numbers, for upload to a GPU (which walks it with the same DDA):
    /// origin (x, y), cell size, samples along x and y, heights row-major in y, and the
    /// lowest and highest height.
    pub fn parts(&self) -> ([f32; 2], f32, usize, usize, &[f32], f32, f32) {
        (
            self.origin,
            self.cell,
            self.nx,
            self.ny,
            &self.heights,
            self.zmin,
            self.zmax,
        )
    }

    #[inline]
    fn vertex(&self, i: usize, j: usize) -> Vec3A {
        Vec3A::new(
            self.origin[0] + i as f32 * self.cell,
            self.origin[1] + j as f32 * self.cell,
            self.heights[j * self.nx + i],
        )
    }

    /// Triangle `k` (0 or 1) of cell (i, j) as numbered by [`Self::intersect`]: `2 * (j * (nx -
    /// 1) + i) + k`, split along the (i, j)–(i+1, j+1) diagonal.
    #[inline]
    pub fn triangle(&self, id: u32) -> [Vec3A; 3] {
        let cell = id as usize / 2;
        let (i, j) = (cell % (self.nx - 1), cell / (self.nx - 1));
        let (a, b, c, d) = (
            self.vertex(i, j),
            self.vertex(i + 1, j),
            self.vertex(i + 1, j + 1),
            self.vertex(i, j + 1),
        );
        if id.is_multiple_of(2) {
            [a, b, c]
        } else {
            [a, c, d]
        }
    }

    /// Walks the cells; `visit(t_hit, triangle id)` for the first cell with a hit (cells are
    /// visited front to back and a cell's triangles lie inside its column, so the first hit is the
    /// closest). Returns (t, triangle id).
    #[inline]
    pub fn intersect(&self, origin: Vec3A, dir: Vec3A, tmax: f32) -> Option<(f32, u32)> {
        let lo = Vec3A::new(self.origin[0], self.origin[1], self.zmin);
        let hi = Vec3A::new(
            self.origin[0] + (self.nx - 1) as f32 * self.cell,
            self.origin[1] + (self.ny - 1) as f32 * self.cell,
            self.zmax,
        );
        // Slab clip against the field's box (padded a hair so flat fields have thickness).
        let pad = Vec3A::new(0.0, 0.0, 1e-6 * (1.0 + self.zmax.abs()));
        let inv = dir.recip();
        let t_a = (lo - pad - origin) * inv;
        let t_b = (hi + pad - origin) * inv;
        let tn = t_a.min(t_b);
        let tf = t_a.max(t_b);
        let sel = |v: Vec3A, k: usize| if dir[k] == 0.0 { None } else { Some(v[k]) };
        let mut t0 = 0.0f32;
        let mut t1 = tmax;
        for k in 0..3 {
            match (sel(tn, k), sel(tf, k)) {
                (Some(n), Some(f)) => {
                    t0 = t0.max(n);
                    t1 = t1.min(f);
                }
                _ => {
                    if origin[k] < lo[k] - pad[k] || origin[k] > hi[k] + pad[k] {
                        return None;
                    }
                }
            }
        }
        if t0 > t1 {
            return None;
        }
        let p = origin + dir * t0;
        let nxc = (self.nx - 1) as i64;
        let nyc = (self.ny - 1) as i64;
        let mut i = floor_i64((p.x - self.origin[0]) / self.cell).clamp(0, nxc - 1);
        let mut j = floor_i64((p.y - self.origin[1]) / self.cell).clamp(0, nyc - 1);
        let step_i: i64 = if dir.x > 0.0 { 1 } else { -1 };
        let step_j: i64 = if dir.y > 0.0 { 1 } else { -1 };
        let next_x = self.origin[0] + (i + (step_i > 0) as i64) as f32 * self.cell;
        let next_y = self.origin[1] + (j + (step_j > 0) as i64) as f32 * self.cell;
        let mut t_max_x = if dir.x != 0.0 {
            (next_x - origin.x) * inv.x
        } else {
            f32::INFINITY
        };
        let mut t_max_y = if dir.y != 0.0 {
            (next_y - origin.y) * inv.y
        } else {
            f32::INFINITY
        };
        let t_dx = if dir.x != 0.0 {
            self.cell * inv.x.abs()
        } else {
            f32::INFINITY
        };
        let t_dy = if dir.y != 0.0 {
            self.cell * inv.y.abs()
        } else {
            f32::INFINITY
        };
        let ray = obvhs::ray::Ray::new(origin, dir, 0.0, tmax);
        // A cell's two triangles lie between its lowest and highest corner, so a ray that
        // crosses the cell's column wholly above (or below) that range cannot hit them. The
        // margin covers the rounding of the heights and the drift of the stepped parameters.
        let z_pad = 1e-6 * (1.0 + self.zmax.abs().max(self.zmin.abs()));
        let z_at = |t: f32| {
            if dir.z == 0.0 {
                origin.z
            } else {
                origin.z + dir.z * t
            }
        };
        let mut t_enter = t0;
        loop {
            let t_exit = t_max_x.min(t_max_y).min(t1);
            let (iu, ju) = (i as usize, j as usize);
            let k0 = ju * self.nx + iu;
            let (h00, h10) = (self.heights[k0], self.heights[k0 + 1]);
            let (h01, h11) = (self.heights[k0 + self.nx], self.heights[k0 + self.nx + 1]);
            let (z_a, z_b) = (z_at(t_enter), z_at(t_exit));
            let margin = z_pad + 1e-4 * (z_a - z_b).abs() + 1e-5 * dir.z.abs() * t_exit;
            let (ray_lo, ray_hi) = (z_a.min(z_b) - margin, z_a.max(z_b) + margin);
            let cell_lo = h00.min(h10).min(h01.min(h11));
            let cell_hi = h00.max(h10).max(h01.max(h11));
            if ray_lo <= cell_hi && ray_hi >= cell_lo {
                let id = 2 * (ju * (self.nx - 1) + iu) as u32;
                let mut best: Option<(f32, u32)> = None;
                for k in 0..2 {
                    let [a, b, c] = self.triangle(id + k);
                    let t = Triangle {
                        v0: a,
                        v1: b,
                        v2: c,
                    }
                    .intersect(&ray);
                    if t.is_finite() && best.is_none_or(|(bt, _)| t < bt) {
                        best = Some((t, id + k));
                    }
                }
                if best.is_some() {
                    return best;
                }
            }
            // Leave the cell through the nearer boundary.
            if t_exit >= t1 {
                return None;
            }
            t_enter = t_exit;
            if t_max_x < t_max_y {
                i += step_i;
                t_max_x += t_dx;
            } else {
                j += step_j;
                t_max_y += t_dy;
            }
            if i < 0 || j < 0 || i >= nxc || j >= nyc {
                return None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::two_level::{InstanceRecord, TwoLevelBvh};
    use crate::accel::{Accel, Ray};

    #[test]
    fn floor_i64_is_floor_for_every_kind_of_value() {
        let xs = [
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999_999_8,
            -2.000_000_2,
            1e-30,
            -1e-30,
            8_388_607.5,
            -8_388_607.5,
            1.5e10,
            -1.5e10,
            1e30,
            -1e30,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        for x in xs {
            assert_eq!(floor_i64(x), x.floor() as i64, "x = {x}");
        }
        let mut s = 0x1234_5678u32;
        for _ in 0..100_000 {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            let x = f32::from_bits(s);
            assert_eq!(floor_i64(x), x.floor() as i64, "x = {x}");
        }
    }

    /// `HeightField::height_at` (what the point cloud clips by) is the surface the renderer
    /// hits: a vertical ray at any (x, y) meets it there.
    #[test]
    fn height_at_is_where_a_vertical_ray_hits_the_field() {
        let hf = wavy_field();
        let acc = HeightFieldAccel::new(&hf);
        let mut rng = ballast_core::Rng::from_seed(11);
        for _ in 0..20_000 {
            let (x, y) = (rng.range(-0.1099, 0.1099), rng.range(-0.0799, 0.0799));
            let (t, _) = acc
                .intersect(
                    Vec3A::new(x as f32, y as f32, 1.0),
                    -Vec3A::Z,
                    f32::INFINITY,
                )
                .expect("a vertical ray over the grid hits it");
            let h = hf.height_at(x, y).unwrap();
            assert!(
                (1.0 - f64::from(t) - h).abs() < 2e-6,
                "({x}, {y}): hit {} against {h}",
                1.0 - t
            );
        }
        for (x, y) in [(-0.1101, 0.0), (0.0, 0.0801), (0.12, -0.09)] {
            assert_eq!(hf.height_at(x, y), None);
        }
    }

    /// A 23 x 17 grid of 1 cm cells over [-0.11, 0.11] x [-0.08, 0.08] with 2 cm of relief.
    fn wavy_field() -> HeightField {
        let (nx, ny) = (23u32, 17u32);
        let heights: Vec<f32> = (0..nx * ny)
            .map(|k| 0.01 * (((k % nx) as f32 * 0.7).sin() + ((k / nx) as f32 * 0.45).cos()) + 0.02)
            .collect();
        HeightField {
            origin: [-0.11, -0.08],
            cell: 0.01,
            nx,
            ny,
            heights,
            material: 0,
        }
    }

    #[test]
    fn dda_hits_equal_the_triangulated_grid_hits() {
        let hf = wavy_field();
        let (nx, ny) = (hf.nx, hf.ny);
        let acc = HeightFieldAccel::new(&hf);
        let tris: Vec<[Vec3A; 3]> = (0..2 * (nx - 1) * (ny - 1))
            .map(|id| acc.triangle(id))
            .collect();
        let rec = InstanceRecord {
            rotation: [0.0, 0.0, 0.0, 1.0],
            translation: [0.0; 3],
            scale: 1.0,
            shape: 0,
            particle_id: 0,
            material: 0,
        };
        let mesh = TwoLevelBvh::build(&[tris], vec![rec], None);
        let mut rng = ballast_core::Rng::from_seed(5);
        let (mut hits, mut n) = (0, 0);
        // Random rays through the band, plus the rays a renderer casts most: grazing ones that
        // cross many cells inside the band, ones leaving the surface (shadow and bounce rays),
        // vertical ones and exactly horizontal ones.
        for kind in 0..5 {
            for _ in 0..4000 {
                let mut o = Vec3A::new(
                    rng.range(-0.2, 0.2) as f32,
                    rng.range(-0.2, 0.2) as f32,
                    rng.range(-0.01, 0.1) as f32,
                );
                let mut d = Vec3A::from(rng.unit_vector().map(|x| x as f32));
                match kind {
                    1 => {
                        o.z = rng.range(0.0, 0.04) as f32;
                        d.z *= 0.02;
                    }
                    2 => {
                        o.x = rng.range(-0.1, 0.1) as f32;
                        o.y = rng.range(-0.07, 0.1) as f32;
                        if let Some(h) = mesh.intersect(&Ray::new(
                            Vec3A::new(o.x, o.y, 1.0),
                            -Vec3A::Z,
                            f32::INFINITY,
                        )) {
                            o.z = 1.0 - h.t + 1e-5;
                        }
                        d.z = d.z.abs();
                    }
                    3 => d = Vec3A::new(0.0, 0.0, if d.z > 0.0 { 1.0 } else { -1.0 }),
                    4 => {
                        o.z = rng.range(0.0, 0.04) as f32;
                        d.z = 0.0;
                    }
                    _ => {}
                }
                let want = mesh.intersect(&Ray::new(o, d, f32::INFINITY));
                let got = acc.intersect(o, d, f32::INFINITY);
                n += 1;
                match (want, got) {
                    (None, None) => {}
                    (Some(w), Some((t, id))) => {
                        hits += 1;
                        assert!((w.t - t).abs() < 1e-6, "t {} vs {t}", w.t);
                        assert_eq!(mesh.triangle(w.instance, w.triangle), acc.triangle(id));
                    }
                    (w, g) => panic!("kind {kind} ray {o} {d}: mesh {w:?} vs field {g:?}"),
                }
            }
        }
        assert!(hits > 3000, "{hits} of {n}");
    }
}
