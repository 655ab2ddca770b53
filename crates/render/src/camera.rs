//! Cameras: top-down pinhole covering the container, orthographic (line-scan emulation) and a
//! ring of oblique pinhole views (for fused point clouds).
//!
//! Conventions (OpenCV): the camera frame has x right, y down, z forward (the viewing
//! direction); pixel (u, v) = (column, row) and *integer* coordinates are pixel centres, so the
//! principal point of a centred W x H image is ((W - 1) / 2, (H - 1) / 2). A world point X maps to
//! camera coordinates `Xc = R X + t` ([`Camera::world_to_camera`] is the 4x4 `[R t; 0 1]`), and for
//! the pinhole `u = fx Xc.x / Xc.z + cx`, `v = fy Xc.y / Xc.z + cy`. For the orthographic camera
//! `u = fx Xc.x + cx`, `v = fy Xc.y + cy` with fx = fy in pixels per metre. Depth passes store
//! `Xc.z` in metres for both.

use glam::{DMat3, DVec3, Vec3A};
use serde::{Deserialize, Serialize};

use crate::accel::Ray;
use crate::scene::Container;

/// Projection model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Projection {
    /// Perspective pinhole.
    Pinhole,
    /// Parallel projection (fx, fy in pixels per metre).
    Orthographic,
}

/// A camera: intrinsics, extrinsics and image size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Projection model.
    pub projection: Projection,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x: pixels (pinhole) or pixels per metre (orthographic).
    pub fx: f64,
    /// Focal length along y (same units as `fx`).
    pub fy: f64,
    /// Principal point x, pixels (integer = pixel centre).
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// World-to-camera rotation, row-major (rows: camera x, y, z axes in world coordinates).
    pub rotation: [[f64; 3]; 3],
    /// World-to-camera translation t (so that Xc = R X + t), metres.
    pub translation: [f64; 3],
}

impl Camera {
    /// A camera at `eye` looking at `target`; `right_hint` fixes the image x axis when the view is
    /// vertical (it is projected onto the image plane).
    pub fn look_at(
        projection: Projection,
        (width, height): (u32, u32),
        (fx, fy): (f64, f64),
        eye: [f64; 3],
        target: [f64; 3],
        right_hint: [f64; 3],
    ) -> Self {
        let eye = DVec3::from(eye);
        let f = (DVec3::from(target) - eye).normalize();
        let mut right = f.cross(DVec3::Z);
        if right.length() < 1e-9 {
            let h = DVec3::from(right_hint);
            right = h - f * f.dot(h);
        }
        let right = right.normalize();
        let down = f.cross(right);
        let r = DMat3::from_cols(right, down, f).transpose();
        let t = -(r * eye);
        let rows = [
            r.row(0).to_array(),
            r.row(1).to_array(),
            r.row(2).to_array(),
        ];
        Camera {
            projection,
            width,
            height,
            fx,
            fy,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
            rotation: rows,
            translation: t.to_array(),
        }
    }

    /// Top-down pinhole over the container centre, image x along world +x and image rows along
    /// world -y (a map view), at the height where the larger container side exactly fills the
    /// image at the floor with field of view `fov_deg` (across the wider image axis).
    pub fn top_down_pinhole(container: &Container, width: u32, height: u32, fov_deg: f64) -> Self {
        let half = (fov_deg.to_radians() / 2.0).tan();
        let px = width.max(height) as f64;
        let f = (px / 2.0) / half;
        // Floor extent seen along the wider axis must cover both sides of the container.
        let need_x = container.size[0] as f64 * px / width as f64;
        let need_y = container.size[1] as f64 * px / height as f64;
        let h = need_x.max(need_y) / 2.0 / half;
        Camera::look_at(
            Projection::Pinhole,
            (width, height),
            (f, f),
            [0.0, 0.0, h],
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
        )
    }

    /// Top-down orthographic camera covering the container, from `height_m` above the floor.
    pub fn top_down_orthographic(
        container: &Container,
        width: u32,
        height: u32,
        height_m: f64,
    ) -> Self {
        let ppm =
            (width as f64 / container.size[0] as f64).min(height as f64 / container.size[1] as f64);
        Camera::look_at(
            Projection::Orthographic,
            (width, height),
            (ppm, ppm),
            [0.0, 0.0, height_m],
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
        )
    }

    /// `n` pinhole views on a ring around the container centre, `elevation_deg` above the
    /// horizon, each aimed at the floor centre and far enough for the container to fit `fov_deg`.
    pub fn oblique_ring(
        container: &Container,
        n: u32,
        width: u32,
        height: u32,
        elevation_deg: f64,
        fov_deg: f64,
    ) -> Vec<Self> {
        let half = (fov_deg.to_radians() / 2.0).tan();
        let f = (width.max(height) as f64 / 2.0) / half;
        let radius_scene = 0.5 * (container.size[0].hypot(container.size[1])) as f64;
        let dist = radius_scene / half.atan().sin();
        let el = elevation_deg.to_radians();
        (0..n)
            .map(|k| {
                let az = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                let eye = [
                    dist * el.cos() * az.cos(),
                    dist * el.cos() * az.sin(),
                    dist * el.sin(),
                ];
                Camera::look_at(
                    Projection::Pinhole,
                    (width, height),
                    (f, f),
                    eye,
                    [0.0; 3],
                    [1.0, 0.0, 0.0],
                )
            })
            .collect()
    }

    /// The 3x3 intrinsic matrix K (pinhole; for orthographic the same layout in pixels per metre).
    pub fn intrinsics(&self) -> [[f64; 3]; 3] {
        [
            [self.fx, 0.0, self.cx],
            [0.0, self.fy, self.cy],
            [0.0, 0.0, 1.0],
        ]
    }

    /// The 4x4 world-to-camera matrix `[R t; 0 0 0 1]`, row-major.
    pub fn world_to_camera(&self) -> [[f64; 4]; 4] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            [r[0][0], r[0][1], r[0][2], t[0]],
            [r[1][0], r[1][1], r[1][2], t[1]],
            [r[2][0], r[2][1], r[2][2], t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    fn r(&self) -> DMat3 {
        DMat3::from_cols(
            self.rotation[0].into(),
            self.rotation[1].into(),
            self.rotation[2].into(),
        )
        .transpose()
    }

    /// Camera centre in world coordinates (for orthographic: the centre of the image plane).
    pub fn position(&self) -> DVec3 {
        -(self.r().transpose() * DVec3::from(self.translation))
    }

    /// The viewing direction (camera +z) in world coordinates.
    pub fn forward(&self) -> DVec3 {
        DVec3::from(self.rotation[2])
    }

    /// The ray through continuous pixel coordinates (u, v) (integer = pixel centre), with a unit
    /// direction, and the cosine between that direction and the optical axis (camera-space depth
    /// of a hit = t x cosine).
    pub fn generate_ray(&self, u: f64, v: f64) -> (Ray, f32) {
        let rt = self.r().transpose();
        let x = (u - self.cx) / self.fx;
        let y = (v - self.cy) / self.fy;
        match self.projection {
            Projection::Pinhole => {
                let d_cam = DVec3::new(x, y, 1.0).normalize();
                let d = rt * d_cam;
                let o = self.position();
                (
                    Ray::new(o.as_vec3a(), d.as_vec3a(), f32::INFINITY),
                    d_cam.z as f32,
                )
            }
            Projection::Orthographic => {
                let o = self.position() + rt * DVec3::new(x, y, 0.0);
                let d = self.forward();
                (Ray::new(o.as_vec3a(), d.as_vec3a(), f32::INFINITY), 1.0)
            }
        }
    }

    /// Projects a world point to (u, v, depth) with depth = camera-space z in metres.
    pub fn project(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let c = self.r() * DVec3::from(p) + DVec3::from(self.translation);
        match self.projection {
            Projection::Pinhole => (
                self.fx * c.x / c.z + self.cx,
                self.fy * c.y / c.z + self.cy,
                c.z,
            ),
            Projection::Orthographic => (self.fx * c.x + self.cx, self.fy * c.y + self.cy, c.z),
        }
    }

    /// Camera-space depth of a world point (metres).
    pub fn depth_of(&self, p: Vec3A) -> f64 {
        self.project([p.x as f64, p.y as f64, p.z as f64]).2
    }
}

/// The kind of a scene's top camera (the config's `render.camera`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraKind {
    /// Perspective pinhole straight down.
    #[default]
    Pinhole,
    /// Parallel projection straight down (line-scan cameras).
    Orthographic,
}

/// Where a top-down pinhole sits over the floor centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Lens {
    /// At the height where the container's larger side fills the field of view `fov_deg`.
    FitContainer {
        /// Field of view across the wider image axis, degrees.
        fov_deg: f64,
    },
    /// At a fixed height with a fixed field of view (the `paper` layout's camera).
    Fixed {
        /// Height of the camera over the floor, metres.
        height_m: f64,
        /// Tangent of half the field of view.
        half_tan: f64,
    },
}

/// The field of view of the default top pinhole and of the oblique ring, degrees.
pub const DEFAULT_FOV_DEG: f64 = 40.0;

/// Elevation of the oblique ring over the horizon, degrees.
pub const RING_ELEVATION_DEG: f64 = 45.0;

/// A scene's top view: the one camera of its dataset images, and the pose that camera-path
/// frames ([`Trajectory`]) carry along their path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TopView {
    /// Projection.
    pub kind: CameraKind,
    /// Placement of a pinhole (an orthographic camera always covers the container).
    pub lens: Lens,
}

impl TopView {
    /// A pinhole covering the container at [`DEFAULT_FOV_DEG`].
    pub fn pinhole() -> Self {
        TopView {
            kind: CameraKind::Pinhole,
            lens: Lens::FitContainer {
                fov_deg: DEFAULT_FOV_DEG,
            },
        }
    }

    /// An orthographic camera covering the container.
    pub fn orthographic() -> Self {
        TopView {
            kind: CameraKind::Orthographic,
            ..Self::pinhole()
        }
    }

    /// The camera of this view over `container` at `width` x `height` pixels.
    pub fn camera(&self, container: &Container, width: u32, height: u32) -> Camera {
        match (self.kind, self.lens) {
            (CameraKind::Orthographic, _) => Camera::top_down_orthographic(
                container,
                width,
                height,
                container.wall_height as f64,
            ),
            (CameraKind::Pinhole, Lens::FitContainer { fov_deg }) => {
                Camera::top_down_pinhole(container, width, height, fov_deg)
            }
            (CameraKind::Pinhole, Lens::Fixed { height_m, half_tan }) => {
                let f = width.max(height) as f64 / 2.0 / half_tan;
                Camera::look_at(
                    Projection::Pinhole,
                    (width, height),
                    (f, f),
                    [0.0, 0.0, height_m],
                    [0.0, 0.0, 0.0],
                    [1.0, 0.0, 0.0],
                )
            }
        }
    }
}

/// The `n` oblique views fused into point clouds, `px` x `px` pixels each: a ring at
/// [`RING_ELEVATION_DEG`] with field of view [`DEFAULT_FOV_DEG`].
pub fn ring_views(container: &Container, n: u32, px: u32) -> Vec<Camera> {
    Camera::oblique_ring(container, n, px, px, RING_ELEVATION_DEG, DEFAULT_FOV_DEG)
}

/// Which view of a scene a camera is. Each view has its own sampler stream
/// ([`ViewRole::seed`]) and file-name suffix ([`ViewRole::suffix`]); `generate` and
/// `render` both take them from here, so a re-render reproduces a dataset's views.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "index", rename_all = "snake_case")]
pub enum ViewRole {
    /// The top view (the dataset images).
    Top,
    /// Oblique ring view `k` (0-based).
    Ring(u32),
    /// Frame `k` (0-based) of a camera path.
    Frame(u32),
}

/// Most frames of one camera path (COCO image ids hold this many per scene and lighting).
pub const MAX_FRAMES: u32 = 100;

impl ViewRole {
    /// The sampler seed of this view of a scene rendered with `seed`. The top view's stream
    /// and the ring's (top stream xor k + 1) are the ones datasets have always used; frames
    /// xor a tag in the high word so no frame shares a ring view's stream.
    pub fn seed(self, seed: u64) -> u64 {
        let base = crate::sampler::mix64(seed);
        match self {
            ViewRole::Top => base,
            ViewRole::Ring(k) => base ^ (k as u64 + 1),
            ViewRole::Frame(k) => base ^ (1 << 32 | (k as u64 + 1)),
        }
    }

    /// The suffix of this view's files: none for the top view (`rgb_sun.png`,
    /// `camera.json`), `_view<k+1>` for ring views, `_frame<kkk>` for frames
    /// (`rgb_sun_frame000.png`, `instance_frame000.png`, `camera_frame000.json`).
    pub fn suffix(self) -> String {
        match self {
            ViewRole::Top => String::new(),
            ViewRole::Ring(k) => format!("_view{}", k + 1),
            ViewRole::Frame(k) => format!("_frame{k:03}"),
        }
    }
}

/// A camera path (the published code's `--render_cam_traj`, a line-scan or inspection-vehicle
/// pass): `frames` images taken at evenly spaced points of a straight segment, each by the
/// scene's top camera (same projection and intrinsics, looking straight down) moved there.
///
/// The segment is `start_m` to `end_m` (floor x, y in metres), or `length_m` long through the
/// floor centre along `direction_deg` (from +x towards +y); with neither, the runner's:
/// along +y, an eighth of the container's y side long. The camera flies `height_m` over the
/// floor (default: the top camera's height).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trajectory {
    /// Frames along the path (1..=[`MAX_FRAMES`]; one frame sits at the start).
    pub frames: u32,
    /// First camera position on the floor plane, `[x, y]` metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_m: Option<[f64; 2]>,
    /// Last camera position, `[x, y]` metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_m: Option<[f64; 2]>,
    /// Direction of travel through the floor centre, degrees from +x towards +y.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction_deg: Option<f64>,
    /// Length of the path through the floor centre, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_m: Option<f64>,
    /// Camera height over the floor, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_m: Option<f64>,
}

/// Why a [`Trajectory`] cannot be used: the field, the value given and what a valid one is.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryError {
    /// The field (`frames`, `start_m`, ...).
    pub field: &'static str,
    /// The value given.
    pub value: String,
    /// What a valid value looks like.
    pub reason: String,
}

impl std::fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}` = {}: {}", self.field, self.value, self.reason)
    }
}

/// Farthest a camera-path coordinate may lie from the floor centre, metres.
const MAX_PATH_M: f64 = 100.0;

impl Trajectory {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> std::result::Result<(), TrajectoryError> {
        let bad = |field: &'static str, value: String, reason: &str| TrajectoryError {
            field,
            value,
            reason: reason.to_string(),
        };
        if !(1..=MAX_FRAMES).contains(&self.frames) {
            return Err(bad(
                "frames",
                self.frames.to_string(),
                &format!("must be 1..{MAX_FRAMES}"),
            ));
        }
        let point_ok = |p: [f64; 2]| p.iter().all(|c| c.is_finite() && c.abs() <= MAX_PATH_M);
        for (field, p) in [("start_m", self.start_m), ("end_m", self.end_m)] {
            if let Some(p) = p.filter(|p| !point_ok(*p)) {
                return Err(bad(
                    field,
                    format!("[{}, {}]", p[0], p[1]),
                    &format!("both coordinates must be finite and within {MAX_PATH_M} m"),
                ));
            }
        }
        match (self.start_m, self.end_m) {
            (Some(_), None) => {
                return Err(bad("end_m", "missing".into(), "give end_m with start_m"))
            }
            (None, Some(_)) => {
                return Err(bad("start_m", "missing".into(), "give start_m with end_m"))
            }
            (Some(_), Some(_)) => {
                for (field, v) in [
                    ("direction_deg", self.direction_deg),
                    ("length_m", self.length_m),
                ] {
                    if let Some(v) = v {
                        return Err(bad(
                            field,
                            v.to_string(),
                            "give either start_m and end_m or direction_deg and length_m",
                        ));
                    }
                }
            }
            (None, None) => {}
        }
        if let Some(d) = self.direction_deg.filter(|d| !d.is_finite()) {
            return Err(bad(
                "direction_deg",
                d.to_string(),
                "must be a finite angle",
            ));
        }
        if let Some(l) = self
            .length_m
            .filter(|l| !(l.is_finite() && (0.0..=2.0 * MAX_PATH_M).contains(l)))
        {
            return Err(bad(
                "length_m",
                l.to_string(),
                &format!("must be 0 to {} m", 2.0 * MAX_PATH_M),
            ));
        }
        if let Some(h) = self
            .height_m
            .filter(|h| !(h.is_finite() && *h > 0.0 && *h <= MAX_PATH_M))
        {
            return Err(bad(
                "height_m",
                h.to_string(),
                &format!("must be above 0 and at most {MAX_PATH_M} m"),
            ));
        }
        Ok(())
    }

    /// The path's two ends on the floor plane over `container`.
    pub fn ends(&self, container: &Container) -> ([f64; 2], [f64; 2]) {
        self.ends_over(container.size[1] as f64)
    }

    /// The direction of a path through the centre, given or the runner's (+y).
    fn direction(&self) -> f64 {
        self.direction_deg.unwrap_or(90.0)
    }

    /// The length of a path through the centre of a floor `depth_m` deep (its y side), given
    /// or the runner's (an eighth of it).
    fn length_over(&self, depth_m: f64) -> f64 {
        self.length_m.unwrap_or(depth_m / 8.0)
    }

    /// [`Trajectory::ends`] over a floor `depth_m` deep (its y side).
    fn ends_over(&self, depth_m: f64) -> ([f64; 2], [f64; 2]) {
        if let (Some(a), Some(b)) = (self.start_m, self.end_m) {
            return (a, b);
        }
        let dir = self.direction().to_radians();
        let len = self.length_over(depth_m);
        let (dx, dy) = (0.5 * len * dir.cos(), 0.5 * len * dir.sin());
        ([-dx, -dy], [dx, dy])
    }

    /// Whether the path stays over a floor of `size_m` (x, y) metres centred on the origin:
    /// past its edge a frame sees only empty floor and gets no annotation, and a path all
    /// beside the sample gave a dataset of empty images without a word. The error names the
    /// end that is off (`start_m` / `end_m`), or for a path through the centre its length
    /// and direction, given or default.
    pub fn check_over(&self, size_m: [f64; 2]) -> std::result::Result<(), TrajectoryError> {
        let (a, b) = self.ends_over(size_m[1]);
        let over = |p: [f64; 2]| p[0].abs() <= 0.5 * size_m[0] && p[1].abs() <= 0.5 * size_m[1];
        let Some((field, p)) = [("start_m", a), ("end_m", b)]
            .into_iter()
            .find(|(_, p)| !over(*p))
        else {
            return Ok(());
        };
        let (field, value) = if self.start_m.is_none() {
            (
                "length_m",
                format!(
                    "{} (direction_deg {})",
                    self.length_over(size_m[1]),
                    self.direction()
                ),
            )
        } else {
            (field, format!("[{}, {}]", p[0], p[1]))
        };
        Err(TrajectoryError {
            field,
            value,
            reason: format!(
                "the path leaves the {} x {} m sample (|x| <= {}, |y| <= {}): past its edge a \
                 frame sees only the empty floor",
                size_m[0],
                size_m[1],
                0.5 * size_m[0],
                0.5 * size_m[1]
            ),
        })
    }

    /// The frames' cameras: `top` (a top-down camera) moved to each point of the path.
    pub fn cameras(&self, top: &Camera, container: &Container) -> Vec<Camera> {
        let (a, b) = self.ends(container);
        let h = self.height_m.unwrap_or_else(|| top.position().z);
        (0..self.frames)
            .map(|k| {
                let t = if self.frames > 1 {
                    k as f64 / (self.frames - 1) as f64
                } else {
                    0.0
                };
                let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
                Camera::look_at(
                    top.projection,
                    (top.width, top.height),
                    (top.fx, top.fy),
                    [x, y, h],
                    [x, y, 0.0],
                    [1.0, 0.0, 0.0],
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_off_the_sample_is_told_by_its_end() {
        let over = |t: &str| {
            let path: Trajectory = serde_json::from_str(&format!("{{\"frames\": 2 {t}}}")).unwrap();
            path.check_over([0.3, 0.5])
        };
        assert_eq!(
            over(r#", "start_m": [-0.1, 0.2], "end_m": [0.15, -0.25]"#),
            Ok(())
        );
        let e = over(r#", "start_m": [0.0, 0.0], "end_m": [0.2, 0.0]"#).unwrap_err();
        assert_eq!((e.field, e.value.as_str()), ("end_m", "[0.2, 0]"));
        // Through the centre: the default length (1/8 of y) fits; a longer one along x not.
        assert_eq!(over(""), Ok(()));
        let e = over(r#", "direction_deg": 0.0, "length_m": 0.4"#).unwrap_err();
        assert_eq!(e.field, "length_m");
        assert!(e.value.contains("0.4 (direction_deg 0)") && e.reason.contains("0.3 x 0.5 m"));
    }

    #[test]
    fn top_down_pinhole_sees_container_corners_at_image_corners() {
        let c = Container {
            size: [0.5, 0.5],
            wall_height: 2.0,
        };
        let cam = Camera::top_down_pinhole(&c, 101, 101, 40.0);
        let (u, v, z) = cam.project([-0.25, 0.25, 0.0]);
        assert!(
            (u - -0.5).abs() < 1e-6 && (v - -0.5).abs() < 1e-6,
            "({u},{v})"
        );
        assert!(z > 0.0);
        // +x is image right, +y is image up.
        let (u2, v2, _) = cam.project([0.1, 0.1, 0.0]);
        assert!(u2 > 50.0 && v2 < 50.0);
    }

    #[test]
    fn generated_ray_reprojects_to_its_pixel() {
        let c = Container {
            size: [1.0, 0.6],
            wall_height: 2.0,
        };
        for cam in [
            Camera::top_down_pinhole(&c, 64, 48, 50.0),
            Camera::top_down_orthographic(&c, 64, 48, 3.0),
            Camera::oblique_ring(&c, 3, 64, 48, 35.0, 50.0).remove(1),
        ] {
            let (ray, cosz) = cam.generate_ray(10.25, 30.5);
            let t = 1.3f32;
            let p = ray.origin + ray.dir * t;
            let (u, v, z) = cam.project([p.x as f64, p.y as f64, p.z as f64]);
            assert!(
                (u - 10.25).abs() < 1e-3 && (v - 30.5).abs() < 1e-3,
                "{:?}: ({u},{v})",
                cam.projection
            );
            let depth0 = cam.project(ray.origin.to_array().map(|x| x as f64)).2;
            assert!((z - depth0 - (t * cosz) as f64).abs() < 1e-4);
        }
    }

    fn path(frames: u32) -> Trajectory {
        Trajectory {
            frames,
            start_m: None,
            end_m: None,
            direction_deg: None,
            length_m: None,
            height_m: None,
        }
    }

    #[test]
    fn every_bad_trajectory_field_is_named() {
        let cases = [
            (path(0), "frames"),
            (path(MAX_FRAMES + 1), "frames"),
            (
                Trajectory {
                    start_m: Some([0.0, f64::NAN]),
                    end_m: Some([0.0, 0.0]),
                    ..path(2)
                },
                "start_m",
            ),
            (
                Trajectory {
                    start_m: Some([0.0, 0.0]),
                    ..path(2)
                },
                "end_m",
            ),
            (
                Trajectory {
                    end_m: Some([0.0, 0.0]),
                    ..path(2)
                },
                "start_m",
            ),
            (
                Trajectory {
                    start_m: Some([0.0, 0.0]),
                    end_m: Some([1e3, 0.0]),
                    ..path(2)
                },
                "end_m",
            ),
            (
                Trajectory {
                    start_m: Some([0.0, 0.0]),
                    end_m: Some([0.1, 0.0]),
                    length_m: Some(0.2),
                    ..path(2)
                },
                "length_m",
            ),
            (
                Trajectory {
                    direction_deg: Some(f64::INFINITY),
                    ..path(2)
                },
                "direction_deg",
            ),
            (
                Trajectory {
                    length_m: Some(-1.0),
                    ..path(2)
                },
                "length_m",
            ),
            (
                Trajectory {
                    height_m: Some(0.0),
                    ..path(2)
                },
                "height_m",
            ),
        ];
        for (t, field) in cases {
            let e = t.validate().unwrap_err();
            assert_eq!(e.field, field, "{t:?}: {e}");
        }
        assert!(path(1).validate().is_ok());
    }

    #[test]
    fn default_path_is_the_runners_eighth_of_the_floor_along_y() {
        let c = Container {
            size: [0.5, 0.4],
            wall_height: 2.0,
        };
        let top = TopView::pinhole().camera(&c, 32, 32);
        let cams = path(2).cameras(&top, &c);
        let (a, b) = (cams[0].position(), cams[1].position());
        assert!(a.x.abs() < 1e-6 && (a.y + 0.025).abs() < 1e-6, "{a}");
        assert!(b.x.abs() < 1e-6 && (b.y - 0.025).abs() < 1e-6, "{b}");
        assert!((a.z - top.position().z).abs() < 1e-12);
        // A point on the floor under frame 0's centre projects to the principal point.
        let (u, v, _) = cams[0].project([a.x, a.y, 0.0]);
        assert!((u - top.cx).abs() < 1e-9 && (v - top.cy).abs() < 1e-9);
        // Along a direction: 90 degrees is +y, 0 degrees +x.
        let along_x = Trajectory {
            direction_deg: Some(0.0),
            length_m: Some(0.2),
            ..path(3)
        };
        let p: Vec<DVec3> = along_x
            .cameras(&top, &c)
            .iter()
            .map(|c| c.position())
            .collect();
        assert!((p[0].x + 0.1).abs() < 1e-12 && (p[2].x - 0.1).abs() < 1e-12);
        assert!(p.iter().all(|q| q.y.abs() < 1e-12));
    }

    #[test]
    fn view_seeds_keep_the_datasets_streams_and_never_meet() {
        let s = 12345;
        let base = crate::sampler::mix64(s);
        assert_eq!(ViewRole::Top.seed(s), base);
        assert_eq!(ViewRole::Ring(0).seed(s), base ^ 1);
        let mut all: Vec<u64> = (0..MAX_FRAMES)
            .flat_map(|k| [ViewRole::Ring(k).seed(s), ViewRole::Frame(k).seed(s)])
            .chain([ViewRole::Top.seed(s)])
            .collect();
        let n = all.len();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), n);
    }
}
