//! The views of a scene, defined once: the top camera of the dataset images (by config and
//! layout), the oblique ring fused into the point cloud, the frames of a camera path and the
//! heightmap's orthographic pass. `generate` renders these, and `ballast-synth render` of a
//! generated scene takes its top view and path from here, so both place the same cameras and
//! seed them the same way ([`ViewRole::seed`]).

use ballast_render::camera::{ring_views, Camera, CameraKind, Lens, TopView, ViewRole};
use ballast_render::Container;

use crate::config::{Config, LayoutName};

/// Height of the `paper` layout's camera over the floor centre, m (`--camera_height 0.7`).
pub const PAPER_CAMERA_HEIGHT_M: f64 = 0.7;

/// Half the field of view's tangent of the `paper` layout's camera: Blender's default lens,
/// 50 mm on a 36 mm sensor (39.6 degrees), which the runner never changes.
pub const PAPER_CAMERA_HALF_TAN: f64 = 18.0 / 50.0;

fn paper_top_view() -> TopView {
    TopView {
        kind: CameraKind::Pinhole,
        lens: Lens::Fixed {
            height_m: PAPER_CAMERA_HEIGHT_M,
            half_tan: PAPER_CAMERA_HALF_TAN,
        },
    }
}

/// The top view a config gives its scenes: orthographic when asked; else the `paper`
/// layout's fixed camera, or a pinhole covering the container.
pub fn top_view(config: &Config) -> TopView {
    match (config.render.camera, config.pile.layout) {
        (CameraKind::Orthographic, _) => TopView::orthographic(),
        (CameraKind::Pinhole, LayoutName::Paper) => paper_top_view(),
        (CameraKind::Pinhole, _) => TopView::pinhole(),
    }
}

/// One view of a scene: what it is (its seed and file suffix) and its camera.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Which view.
    pub role: ViewRole,
    /// Its camera.
    pub camera: Camera,
}

impl View {
    /// The sampler seed of this view in a scene whose recipe's render seed is `render_seed`.
    pub fn seed(&self, render_seed: u64) -> u64 {
        self.role.seed(render_seed)
    }
}

/// Every camera of one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneViews {
    /// The top view (the dataset images, rendered under every lighting).
    pub top: View,
    /// The oblique ring (point cloud only; empty when no cloud is written).
    pub ring: Vec<View>,
    /// The camera-path frames (each under every lighting, annotated like the top view).
    pub frames: Vec<View>,
    /// The orthographic top-down camera of the heightmap (depth only, never traced).
    pub heightmap: Camera,
}

impl SceneViews {
    /// The annotated views: the top view, then the frames in path order.
    pub fn annotated(&self) -> impl Iterator<Item = &View> {
        std::iter::once(&self.top).chain(&self.frames)
    }
}

/// The cameras of a scene of `config` over `container`.
pub fn scene_views(config: &Config, container: &Container) -> SceneViews {
    let res = config.render.resolution;
    let top = top_view(config).camera(container, res, res);
    let ring = if config.outputs.pointcloud {
        views(
            ViewRole::Ring,
            ring_views(
                container,
                config.annotate.oblique_views,
                config.annotate.oblique_resolution,
            ),
        )
    } else {
        Vec::new()
    };
    let frames = config
        .render
        .trajectory
        .as_ref()
        .map(|t| views(ViewRole::Frame, t.cameras(&top, container)))
        .unwrap_or_default();
    let hres = config.annotate.heightmap_resolution;
    SceneViews {
        top: View {
            role: ViewRole::Top,
            camera: top,
        },
        ring,
        frames,
        heightmap: Camera::top_down_orthographic(
            container,
            hres,
            hres,
            container.wall_height as f64,
        ),
    }
}

fn views(role: fn(u32) -> ViewRole, cameras: Vec<Camera>) -> Vec<View> {
    (0..)
        .map(role)
        .zip(cameras)
        .map(|(role, camera)| View { role, camera })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballast_render::camera::Projection;

    #[test]
    fn paper_camera_sits_at_the_runner_height_with_blenders_default_lens() {
        let config = Config::parse("[pile]\nlayout = \"paper\"\n", "p.toml").unwrap();
        let c = Container {
            size: [0.5, 0.5],
            wall_height: 2.0,
        };
        let cam = top_view(&config).camera(&c, 1000, 1000);
        assert!((cam.position().z - PAPER_CAMERA_HEIGHT_M).abs() < 1e-12);
        // The image edge at the floor is 0.7 m x 18/50 from the centre.
        let (u, _, _) = cam.project([PAPER_CAMERA_HEIGHT_M * PAPER_CAMERA_HALF_TAN, 0.0, 0.0]);
        assert!((u - 999.5).abs() < 1e-6, "{u}");
        assert_eq!(cam.projection, Projection::Pinhole);
    }

    #[test]
    fn frames_follow_the_path_with_the_top_cameras_intrinsics() {
        let config = Config::parse(
            "[render]\nresolution = 64\n[render.trajectory]\nframes = 3\nstart_m = [-0.1, 0.0]\nend_m = [0.1, 0.05]\nheight_m = 0.9\n",
            "t.toml",
        )
        .unwrap();
        let c = Container {
            size: [0.5, 0.5],
            wall_height: 2.0,
        };
        let v = scene_views(&config, &c);
        assert_eq!(v.frames.len(), 3);
        let want = [[-0.1, 0.0], [0.0, 0.025], [0.1, 0.05]];
        for (k, (f, w)) in v.frames.iter().zip(want).enumerate() {
            assert_eq!(f.role, ViewRole::Frame(k as u32));
            let p = f.camera.position();
            assert!(
                (p.x - w[0]).abs() < 1e-12 && (p.y - w[1]).abs() < 1e-12,
                "frame {k}: {p}"
            );
            assert!((p.z - 0.9).abs() < 1e-12);
            assert_eq!(f.camera.intrinsics(), v.top.camera.intrinsics());
            // Straight down: the optical axis is -z.
            assert!((f.camera.forward().z + 1.0).abs() < 1e-12);
        }
        // Every view has its own sampler stream.
        let mut seeds: Vec<u64> = std::iter::once(&v.top)
            .chain(&v.ring)
            .chain(&v.frames)
            .map(|x| x.seed(7))
            .collect();
        let n = seeds.len();
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!(seeds.len(), n);
    }
}
