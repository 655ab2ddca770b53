//! The Rapier world: container, convex particle colliders, the drop / shake / settle loop.

use crate::{Container, PileError, SettleStats, Shake};
use ballast_shapes::{hull, Library};
use rapier3d::prelude::*;

/// Per-shape collision data, validated once: the hull rebuilt with parry's `try_convex_hull`
/// (its `convex_hull` can panic on degenerate input), its volume, and the bounding radius of the
/// render mesh and hull about the origin (d_eq = 1 units).
pub(crate) struct ShapeCache {
    pub hull_points: Vec<Vec<Vector>>,
    pub hull_indices: Vec<Vec<[u32; 3]>>,
    pub hull_volume: Vec<f64>,
    pub radius: Vec<f64>,
}

impl ShapeCache {
    pub fn new(lib: &Library) -> Result<Self, PileError> {
        let mut c = ShapeCache {
            hull_points: Vec::new(),
            hull_indices: Vec::new(),
            hull_volume: Vec::new(),
            radius: Vec::new(),
        };
        for s in &lib.shapes {
            let bad = |reason: String| PileError::BadHull {
                shape: s.id,
                name: s.name.clone(),
                reason,
            };
            // The shapes' hulls are simplified and may leave render vertices slightly outside;
            // those vertices join the hull, so the collider contains the render mesh and
            // render meshes cannot interpenetrate beyond the solver's own error. The hull is
            // rebuilt in f64 and checked (ballast_shapes::hull), then handed to parry as a
            // convex mesh: parry's own hull is f32 and not reliable on such inputs.
            let mut src: Vec<[f64; 3]> = if s.hull.vertices.len() >= 4 {
                s.hull.vertices.clone()
            } else {
                s.mesh.vertices.clone()
            };
            if s.hull.vertices.len() >= 4 {
                let excess = hull::plane_excess(&s.hull, &s.mesh.vertices);
                src.extend(
                    s.mesh
                        .vertices
                        .iter()
                        .zip(excess)
                        .filter(|(_, h)| *h > 1e-4)
                        .map(|(v, _)| *v),
                );
            }
            let full = hull::convex_hull(&src).map_err(|e| bad(e.to_string()))?;
            let vol = full.signed_volume();
            if !(vol.is_finite() && vol > 1e-6) {
                return Err(bad(format!("hull volume {vol} is not positive")));
            }
            let hp: Vec<Vector> = full
                .vertices
                .iter()
                .map(|v| Vector::new(v[0] as f32, v[1] as f32, v[2] as f32))
                .collect();
            let hi = full.triangles;
            let r = s
                .mesh
                .vertices
                .iter()
                .chain(&s.hull.vertices)
                .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
                .fold(0.0, f64::max);
            c.hull_points.push(hp);
            c.hull_indices.push(hi);
            c.hull_volume.push(vol);
            c.radius.push(r);
        }
        Ok(c)
    }

    /// A collider for `shape` scaled by `scale`, with density chosen so its mass is `mass`.
    fn collider(&self, shape: u32, scale: f64, mass: f64) -> Option<ColliderBuilder> {
        // `scale` and `mass` here are already in simulation units (see `simulate`).
        let k = shape as usize;
        let pts: Vec<Vector> = self.hull_points[k]
            .iter()
            .map(|p| *p * scale as f32)
            .collect();
        let vol = self.hull_volume[k] * scale.powi(3);
        ColliderBuilder::convex_mesh(pts, &self.hull_indices[k])
            .map(|b| b.density((mass / vol) as f32))
    }
}

/// A body to create.
pub(crate) struct BodyInit {
    pub shape: u32,
    pub scale: f64,
    pub mass: f64,
    pub translation: [f64; 3],
    pub rotation: [f64; 4],
}

/// A height-field floor (the fines surface): heights at grid vertices, row-major over y then
/// x, `nx` x `ny` vertices spanning the container.
pub(crate) struct SurfaceField {
    pub nx: usize,
    pub ny: usize,
    /// heights[j * nx + i] at x = -w/2 + i w/(nx-1), y = -d/2 + j d/(ny-1).
    pub heights: Vec<f64>,
    /// Build it as solid columns standing on the floor (one box per grid cell, as high as its
    /// corners' mean) instead of a triangle sheet: heavy rocks piling on the base terrain
    /// pushed through the sheet (a fi39 probe: one never came to rest, at 8 m/s), while a
    /// box cannot be passed through; the steps are a fraction of a millimetre on its slopes.
    pub solid: bool,
}

/// Simulation settings.
pub(crate) struct SimSetup {
    pub container: Container,
    pub length_unit: f64,
    pub dt: f64,
    pub solver_iterations: usize,
    pub friction: f64,
    pub restitution: f64,
    pub linear_damping: f64,
    pub angular_damping: f64,
    pub shake: Shake,
    pub drop_time_s: f64,
    pub rest_speed: f64,
    pub rest_hold_s: f64,
    pub max_steps: usize,
    pub stage: &'static str,
    pub shake_azimuth0: f64,
    /// Run the final relaxation (phase 4).
    pub relax: bool,
}

/// Translation and unit quaternion [x, y, z, w].
pub(crate) type PoseF64 = ([f64; 3], [f64; 4]);

const G: f64 = 9.81;
/// Length of the final relaxation (phase 4), s.
const RELAX_TIME_S: f64 = 0.4;
/// Damping during the relaxation, 1/s.
const RELAX_DAMPING: f32 = 20.0;

/// Simulates `dynamic` bodies among `fixed` ones in the container (optionally over a
/// height-field floor) until all are at rest. Returns the final poses of the dynamic bodies.
pub(crate) fn simulate(
    shapes: &ShapeCache,
    dynamic: &[BodyInit],
    fixed: &[BodyInit],
    surface: Option<&SurfaceField>,
    s: &SimSetup,
) -> Result<(Vec<PoseF64>, SettleStats), PileError> {
    // Length scaling: parry 0.31's convex-vs-triangle contacts let polyhedra of a few mm fall
    // through a triangle mesh even where it is flat (a probe: 6 mm hulls fell, 60 mm ones and
    // 3 mm balls held), so the simulation runs in a world magnified by `k` with gravity
    // magnified by `k` as well: positions then scale by exactly `k` at every time, and the
    // motion is the same up to the solver's scale-dependent tolerances. The median stone is
    // magnified to 0.5 m (it was 5 cm): parry's f32 penetration query (EPA) between two ~1 cm
    // hulls of the dense pile reported them 2 mm apart while they overlapped by 1.5 mm, so the
    // solver never separated them; at the larger scale the same piles end at 0.2-0.3 mm.
    let k = (0.5 / s.length_unit).max(1.0);
    let kf = k as f32;
    let mut world = PhysicsWorld::default();
    let ip = &mut world.integration_parameters;
    ip.dt = s.dt as f32;
    ip.length_unit = (s.length_unit * k) as f32;
    ip.num_solver_iterations = s.solver_iterations;
    // Tuned on dense piles (1,400 stones, render-mesh penetration measured): stiffer contacts
    // than the default 30 Hz (a heavy pile squeezes soft contacts by millimetres; 200 / 300 Hz
    // rather than 100 / 200 since the Qhull-built library, whose dense pile left one small
    // stone 5 mm deep before relaxation at the softer setting; at 400 Hz against resting
    // stones a seed-11 dense pile kept one stone rocking past the step cap), a wider
    // speculative margin (0.3 length units: falling stones no longer meet their neighbours
    // already deep inside them), and a faster allowed correction so the final relaxation
    // separates what still overlaps.
    ip.contact_softness.natural_frequency = 200.0;
    ip.static_contact_softness.natural_frequency = 300.0;
    ip.normalized_prediction_distance = 0.3;
    ip.normalized_max_corrective_velocity = 20.0;
    let gk = G * k;
    world.gravity = Vector::new(0.0, 0.0, -gk as f32);

    let friction = s.friction as f32;
    let restitution = s.restitution as f32;
    let c = s.container;
    let (hx, hy, h) = (
        (c.width * k) as f32 / 2.0,
        (c.depth * k) as f32 / 2.0,
        (c.wall_height * k) as f32,
    );
    // Thick static boxes: a thin wall lets fast bodies through.
    let t = 0.25f32 * kf;
    let ground = world.insert_body(RigidBodyBuilder::fixed());
    let statics = [
        (
            Vector::new(0.0, 0.0, -t),
            Vector::new(hx + 2.0 * t, hy + 2.0 * t, t),
        ),
        (
            Vector::new(-hx - t, 0.0, h / 2.0),
            Vector::new(t, hy + 2.0 * t, h / 2.0),
        ),
        (
            Vector::new(hx + t, 0.0, h / 2.0),
            Vector::new(t, hy + 2.0 * t, h / 2.0),
        ),
        (
            Vector::new(0.0, -hy - t, h / 2.0),
            Vector::new(hx + 2.0 * t, t, h / 2.0),
        ),
        (
            Vector::new(0.0, hy + t, h / 2.0),
            Vector::new(hx + 2.0 * t, t, h / 2.0),
        ),
    ];
    // With a fines surface the height field is the floor: a coplanar box under it where the
    // surface meets z = 0 would make two contact manifolds fight and bodies rock forever.
    let skip = usize::from(surface.is_some_and(|f| !f.solid));
    for &(center, half) in &statics[skip..] {
        let col = ColliderBuilder::cuboid(half.x, half.y, half.z)
            .translation(center)
            .friction(friction)
            .restitution(restitution);
        world.insert_collider(col, Some(ground));
    }
    if let Some(f) = surface.filter(|f| f.solid) {
        let (cx, cy) = (2.0 * hx / (f.nx - 1) as f32, 2.0 * hy / (f.ny - 1) as f32);
        let mut boxes = Vec::with_capacity((f.nx - 1) * (f.ny - 1));
        for j in 0..f.ny - 1 {
            for i in 0..f.nx - 1 {
                let at = |a: usize, b: usize| f.heights[b * f.nx + a];
                let z = 0.25 * (at(i, j) + at(i + 1, j) + at(i, j + 1) + at(i + 1, j + 1)) * k;
                if z <= 0.0 {
                    continue;
                }
                let half = (z as f32) / 2.0;
                let centre = Vector::new(
                    -hx + (i as f32 + 0.5) * cx,
                    -hy + (j as f32 + 0.5) * cy,
                    half,
                );
                boxes.push((
                    Pose::from_translation(centre),
                    SharedShape::cuboid(cx / 2.0, cy / 2.0, half),
                ));
            }
        }
        if !boxes.is_empty() {
            let col = ColliderBuilder::compound(boxes)
                .friction(friction)
                .restitution(restitution);
            world.insert_collider(col, Some(ground));
        }
    } else if let Some(f) = surface {
        // The surface as a triangle mesh over its grid. (parry 0.31's HeightField let convex
        // bodies fall through a bumpy surface in a probe, while the same grid as a TriMesh
        // held them; the grid is the same either way.)
        let mut v = Vec::with_capacity(f.nx * f.ny);
        for j in 0..f.ny {
            let y = -hy + 2.0 * hy * j as f32 / (f.ny - 1) as f32;
            for i in 0..f.nx {
                let x = -hx + 2.0 * hx * i as f32 / (f.nx - 1) as f32;
                v.push(Vector::new(x, y, (f.heights[j * f.nx + i] * k) as f32));
            }
        }
        let mut t = Vec::with_capacity(2 * (f.nx - 1) * (f.ny - 1));
        for j in 0..f.ny - 1 {
            for i in 0..f.nx - 1 {
                let a = (j * f.nx + i) as u32;
                let n = f.nx as u32;
                t.push([a, a + 1, a + 1 + n]);
                t.push([a, a + 1 + n, a + n]);
            }
        }
        let col = ColliderBuilder::trimesh(v, t)
            .map_err(|e| PileError::InvalidConfig {
                field: "fines",
                value: format!("{e:?}"),
                reason: "the fines surface could not be made a collider",
            })?
            .friction(friction)
            .restitution(restitution);
        world.insert_collider(col, Some(ground));
    }
    for b in fixed {
        let body = world.insert_body(RigidBodyBuilder::fixed().pose(pose(b, k)));
        let col = shapes
            .collider(b.shape, b.scale * k, b.mass * k.powi(3))
            .expect("hull validated in ShapeCache")
            .friction(friction)
            .restitution(restitution);
        world.insert_collider(col, Some(body));
    }
    let mut handles = Vec::with_capacity(dynamic.len());
    let mut radii = Vec::with_capacity(dynamic.len());
    for b in dynamic {
        let body = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(pose(b, k))
                .linear_damping(s.linear_damping as f32)
                .angular_damping(s.angular_damping as f32),
        );
        let col = shapes
            .collider(b.shape, b.scale * k, b.mass * k.powi(3))
            .expect("hull validated in ShapeCache")
            .friction(friction)
            .restitution(restitution);
        world.insert_collider(col, Some(body));
        handles.push(body);
        radii.push((shapes.radius[b.shape as usize] * b.scale * k) as f32);
    }

    let dt = s.dt;
    let drop_steps = (s.drop_time_s / dt).ceil() as usize;
    let half_period = ((s.shake.period_s / 2.0) / dt).ceil().max(1.0) as usize;
    let shake_steps = if s.shake.count > 0 {
        2 * half_period * s.shake.count as usize
    } else {
        0
    };
    let hold_steps = (s.rest_hold_s / dt).ceil() as usize;
    let tilt = s.shake.tilt_deg.to_radians();

    let max_speed = |world: &PhysicsWorld| -> f32 {
        handles
            .iter()
            .zip(&radii)
            .map(|(&hd, &r)| {
                let b = &world.bodies[hd];
                (b.linvel().length() + b.angvel().length() * r) / kf
            })
            .fold(0.0f32, f32::max)
    };

    let mut step = 0usize;
    let mut quiet = 0usize;
    // Phase 1: free fall until at rest or drop_time_s.
    while step < drop_steps.min(s.max_steps) {
        world.step();
        step += 1;
        if (max_speed(&world) as f64) < s.rest_speed {
            quiet += 1;
            if quiet > hold_steps {
                break;
            }
        } else {
            quiet = 0;
        }
    }
    // Phase 2: shakes. Changing gravity does not wake sleeping bodies: wake them every change.
    let mut shaken = 0usize;
    while shaken < shake_steps && step < s.max_steps {
        let k = shaken / (2 * half_period);
        let tilted = (shaken / half_period).is_multiple_of(2);
        if shaken.is_multiple_of(half_period) {
            world.gravity = if tilted {
                let az = s.shake_azimuth0 + k as f64 * std::f64::consts::FRAC_PI_2;
                Vector::new(
                    (gk * tilt.sin() * az.cos()) as f32,
                    (gk * tilt.sin() * az.sin()) as f32,
                    (-gk * tilt.cos()) as f32,
                )
            } else {
                Vector::new(0.0, 0.0, -gk as f32)
            };
            world.wake_up_all(true);
        }
        world.step();
        step += 1;
        shaken += 1;
    }
    world.gravity = Vector::new(0.0, 0.0, -gk as f32);
    // Phase 3: settle. A particle that stays put for rest_hold_s (see `Settling::step`) is at
    // rest and is frozen (made fixed) from then on; the pile is at rest when every particle
    // is. Freezing is what sleeping does per contact island, done per body: in a large pile
    // one island would otherwise stay awake as long as any single stone rocks.
    let mut settling = Settling {
        quiet_of: vec![0; handles.len()],
        frozen: vec![false; handles.len()],
        n_frozen: 0,
        prev: handles
            .iter()
            .map(|&hd| (world.bodies[hd].translation(), *world.bodies[hd].rotation()))
            .collect(),
        window: s.rest_speed * s.rest_hold_s,
        hold_steps,
        kf,
    };
    let mut speed = max_speed(&world) as f64;
    let mut at_rest = handles.is_empty();
    while step < s.max_steps && !at_rest {
        world.step();
        step += 1;
        speed = settling.step(&mut world, &handles, &radii);
        at_rest = settling.n_frozen == handles.len();
    }
    // Phase 3b: a few stones still creep at the cap, the rest of the pile long frozen: one
    // wedged against a wall or a frozen neighbour, jittering under the contact correction and
    // gravity (a default fi7 scene had one, 15 mm from the wall, moving 0.03 m/s after 40 s).
    // They are damped hard for a second and then frozen where they are, as a fixed-length
    // simulation (the Blender pipeline's 250 frames) would leave them; the relaxation below
    // still separates any overlap. Only piles that would otherwise fail take this path, so
    // every other pile keeps its poses; a pile with more stragglers is still an error.
    let mut damped_steps = 0usize;
    let mut forced = 0usize;
    let stragglers = handles.len() - settling.n_frozen;
    if !at_rest && stragglers <= (handles.len() / 50).max(1) {
        for (q, &hd) in handles.iter().enumerate() {
            if !settling.frozen[q] {
                let b = &mut world.bodies[hd];
                b.set_linear_damping(RELAX_DAMPING);
                b.set_angular_damping(RELAX_DAMPING);
            }
        }
        let budget = ((1.0 / dt).ceil() as usize).min(s.max_steps / 4);
        while damped_steps < budget && !at_rest {
            world.step();
            damped_steps += 1;
            speed = settling.step(&mut world, &handles, &radii);
            at_rest = settling.n_frozen == handles.len();
        }
        step += damped_steps;
        for (q, &hd) in handles.iter().enumerate() {
            if !settling.frozen[q] {
                settling.frozen[q] = true;
                forced += 1;
                world.bodies[hd].set_body_type(RigidBodyType::Fixed, true);
            }
        }
        at_rest = true;
    }
    if !at_rest {
        return Err(PileError::NotSettled {
            stage: s.stage,
            steps: step,
            sim_time: step as f64 * dt,
            max_speed: speed,
            rest_speed: s.rest_speed,
        });
    }
    // Phase 4: relax. Stones that came to rest slightly interpenetrated (the solver's soft
    // contacts under a heavy pile) stay so once frozen; a few steps with every stone dynamic,
    // no gravity and heavy damping let the contact correction push such pairs apart while
    // nothing else moves.
    world.gravity = Vector::ZERO;
    for &hd in handles.iter().filter(|_| s.relax) {
        let b = &mut world.bodies[hd];
        b.set_body_type(RigidBodyType::Dynamic, true);
        b.set_linvel(Vector::ZERO, true);
        b.set_angvel(Vector::ZERO, true);
        b.set_linear_damping(RELAX_DAMPING);
        b.set_angular_damping(RELAX_DAMPING);
    }
    if s.relax {
        // More stabilization passes: chains of slightly overlapping stones pressed against a
        // wall only separate when the position correction propagates along the chain.
        world
            .integration_parameters
            .num_internal_stabilization_iterations = 8;
    }
    let before: Vec<Vector> = handles
        .iter()
        .map(|&hd| world.bodies[hd].translation())
        .collect();
    let relax_steps = if s.relax {
        (RELAX_TIME_S / dt).ceil() as usize
    } else {
        0
    };
    for _ in 0..relax_steps {
        world.step();
    }
    let relax_shift = handles
        .iter()
        .zip(&before)
        .map(|(&hd, &b)| ((world.bodies[hd].translation() - b).length() / kf) as f64)
        .fold(0.0, f64::max);
    let poses = handles
        .iter()
        .map(|&hd| {
            let b = &world.bodies[hd];
            let t = b.translation();
            let q = b.rotation().normalize();
            let q = [q.x as f64, q.y as f64, q.z as f64, q.w as f64];
            let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
            (
                [t.x as f64 / k, t.y as f64 / k, t.z as f64 / k],
                [q[0] / n, q[1] / n, q[2] / n, q[3] / n],
            )
        })
        .collect();
    Ok((
        poses,
        SettleStats {
            steps: step + relax_steps,
            sim_time_s: (step + relax_steps) as f64 * dt,
            final_max_speed: speed,
            relax_max_shift: relax_shift,
            at_rest,
            damped_steps,
            forced_to_rest: forced,
        },
    ))
}

/// Phase 3's record of which stones are at rest.
struct Settling {
    /// Consecutive steps each stone stayed within the window.
    quiet_of: Vec<usize>,
    /// Stones at rest, made fixed.
    frozen: Vec<bool>,
    n_frozen: usize,
    /// Where each stone was when its quiet spell began.
    prev: Vec<(Vector, Rotation)>,
    /// Largest drift of a stone at rest over `hold_steps`, m (rest_speed x rest_hold_s).
    window: f64,
    hold_steps: usize,
    /// Physics units per metre.
    kf: f32,
}

impl Settling {
    /// The bookkeeping after one `world.step()`: freezes the stones that stayed put for
    /// `hold_steps` and returns the fastest unfrozen one's speed, m/s.
    fn step(
        &mut self,
        world: &mut PhysicsWorld,
        handles: &[RigidBodyHandle],
        radii: &[f32],
    ) -> f64 {
        let mut speed = 0.0f64;
        for (q, (&hd, &r)) in handles.iter().zip(radii).enumerate() {
            if self.frozen[q] {
                continue;
            }
            let b = &world.bodies[hd];
            // At rest = has not drifted from where it was rest_hold_s ago by more than
            // rest_speed x rest_hold_s (translation plus rotation times bounding radius). A
            // displacement window, not the instantaneous velocity: stones wedged between
            // fixed ones carry solver bias velocities and contact jitter without going
            // anywhere.
            let (t, rot) = (b.translation(), *b.rotation());
            let (t0, r0) = self.prev[q];
            let ang = (r0.inverse() * rot).normalize();
            let angle = 2.0 * ang.w.abs().min(1.0).acos();
            let drift = (((t - t0).length() + angle * r) / self.kf) as f64;
            let vel = ((b.linvel().length() + b.angvel().length() * r) / self.kf) as f64;
            speed = speed.max(vel);
            if drift <= self.window {
                self.quiet_of[q] += 1;
                if self.quiet_of[q] >= self.hold_steps {
                    self.frozen[q] = true;
                    self.n_frozen += 1;
                }
            } else {
                self.quiet_of[q] = 0;
                self.prev[q] = (t, rot);
            }
        }
        for (q, &hd) in handles.iter().enumerate() {
            if self.frozen[q] && !world.bodies[hd].is_fixed() {
                world.bodies[hd].set_body_type(RigidBodyType::Fixed, true);
            }
        }
        speed
    }
}

fn pose(b: &BodyInit, k: f64) -> Pose {
    let t = b.translation.map(|x| x * k);
    let q = b.rotation;
    Pose::from_parts(
        Vector::new(t[0] as f32, t[1] as f32, t[2] as f32),
        Rotation::from_xyzw(q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32).normalize(),
    )
}
