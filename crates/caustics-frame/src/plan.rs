//! The frame's plan, host code without a GPU, unit-tested here: what `prepare_frame` decides
//! from the scene, the camera and the water of time t ([`FramePlan`]: the light view, the
//! camera bases, whether the camera is in the water, the caustics gather's cell), and what
//! follows for the passes ([`FrameParams`]: which way each layer is made, the IORs and the
//! media they use).

use caustics_core::medium::Medium;
use caustics_core::phase::PhaseFunction;
use caustics_core::scene::Scene;
use caustics_core::shader_types::LightDesc;
use caustics_core::water;
use caustics_denoise::gpu::LowCamera;
use caustics_raster::MapMethod;
use caustics_raster::caustics_gather;
use caustics_raster::{
    BeamCamera, CameraBasis, GatherBranch, LightView, PinholeCamera, TexelFlux, WaterGridLayout,
    grid_bounds,
};
use glam::{Mat4, Vec2, Vec3};

use crate::breakage::Breakage;
use crate::error::{GpuFrameError, Result, pass_err};
use crate::settings::*;

/// The widest cell of the surface-caustics gather, in metres (its pixel kernels reach four
/// cells at most: farther pixels whose footprint is wider gather within that, fewer photons,
/// the same mean).
pub(crate) const MAX_CAUSTICS_CELL: f32 = 0.25;

/// Device memory the frame's passes allocate per caustics-map texel, besides its records
/// (the map's position and normal images and buffers, its depth): measured on lavapipe
/// (`tests/record_frame.rs`, which holds [`frame_memory_bytes`] to the allocator).
const BYTES_PER_TEXEL: u64 = 68;
/// The same for a traced map ([`MapMethod::Traced`]): its two buffers, no images.
const TRACED_BYTES_PER_TEXEL: u64 = 32;
/// A traced map's scratch per texel of its chunk (a ray and a hit), at most
/// `caustics_raster::caustics_map::TRACED_CHUNK_TEXELS` texels.
const TRACED_SCRATCH_BYTES_PER_TEXEL: u64 = 80;
/// Per texel of each traced map (refracted, reflected, one-bounce): the trace's rays and hits.
const BYTES_PER_MAP_TEXEL: u64 = 92;
/// Per record of the traced maps (a texel per map and channel): the record and the gather's
/// photon, list and bucket entries.
const BYTES_PER_RECORD: u64 = 94;
/// Per full-resolution pixel: the G-buffers through the water and their traces, the half
/// ones, the gathers' and the image stage's buffers.
const BYTES_PER_PIXEL: u64 = 1362;
/// What does not grow with the sizes.
const BYTES_FIXED: u64 = 1 << 20;

/// About how many bytes of device memory the passes of a `width x height` frame with a
/// `map_side`^2 caustics map, `maps` traced maps and `channels` records per map texel
/// allocate, the traced scene not included.
pub(crate) fn frame_memory_bytes(
    map_side: u32,
    (maps, channels): (u64, u64),
    width: u32,
    height: u32,
    method: MapMethod,
) -> u64 {
    let texels = u64::from(map_side) * u64::from(map_side);
    let pixels = u64::from(width) * u64::from(height);
    let map = match method {
        MapMethod::Raster => BYTES_PER_TEXEL * texels,
        MapMethod::Traced => {
            TRACED_BYTES_PER_TEXEL * texels
                + TRACED_SCRATCH_BYTES_PER_TEXEL
                    * texels.min(u64::from(
                        caustics_raster::caustics_map::TRACED_CHUNK_TEXELS,
                    ))
        }
    };
    map + BYTES_PER_MAP_TEXEL * maps * texels
        + BYTES_PER_RECORD * maps * channels * texels
        + BYTES_PER_PIXEL * pixels
        + BYTES_FIXED
}

/// The error for a frame that needs `need` bytes where `free` are left, naming the larger
/// caustics map that fits at this size (or the image as what to lower).
pub(crate) fn memory_error(
    map_side: u32,
    records_per_texel: (u64, u64),
    (width, height): (u32, u32),
    method: MapMethod,
    need: u64,
    free: u64,
) -> GpuFrameError {
    let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
    let fits = std::iter::successors(Some(map_side / 2), |s| (*s > 16).then_some(s / 2))
        .filter(|&s| s >= 16)
        .find(|&s| frame_memory_bytes(s, records_per_texel, width, height, method) <= free);
    let way_out = match fits {
        Some(s) => format!(
            "a {s}^2 map fits (`caustics_map = {s}`, `--caustics-map {s}`, about {:.0} MiB), or use a smaller image",
            mib(frame_memory_bytes(
                s,
                records_per_texel,
                width,
                height,
                method
            ))
        ),
        None => format!(
            "no caustics map fits at this size: use a smaller image (`--width`, `--height`) \
             than {width}x{height}"
        ),
    };
    GpuFrameError::OutOfMemory(format!(
        "the caustics map of {map_side}^2 texels (`caustics_map`, `--caustics-map`) at \
         {width}x{height} needs about {:.0} MiB of GPU memory, and the device has {:.0} MiB \
         free: {way_out}",
        mib(need),
        mib(free)
    ))
}

/// The per-frame state `prepare_frame` hands to `record_frame`.
pub(crate) struct FramePlan {
    pub(crate) view: LightView,
    pub(crate) basis: CameraBasis,
    pub(crate) basis_half: CameraBasis,
    pub(crate) camera_in_water: bool,
    pub(crate) grid_layout: Option<WaterGridLayout>,
    /// The water grid's upper bounds corner, for the visibility rays' offset.
    pub(crate) water_top: Vec3,
    /// The angle of one full-resolution pixel.
    pub(crate) pixel_angle: f32,
    /// The surface-caustics gather's hash cell: the pixel kernel at the scene's middle, or
    /// the caustics map's texel on the water, whichever is wider.
    pub(crate) caustics_cell: f32,
}

impl FramePlan {
    /// The plan of a frame whose water is `grid`, seen through `camera` at `size` and
    /// `half_size`.
    pub(crate) fn new(
        scene: &Scene,
        camera: &PinholeCamera,
        size: (u32, u32),
        half_size: (u32, u32),
        grid: &water::WaterGrid,
        scene_bounds: (Vec3, Vec3),
        map_size: u32,
    ) -> Result<Self> {
        let (min, max) = grid_bounds(grid)
            .ok_or_else(|| GpuFrameError::Pass("the water grid is empty".to_string()))?;
        let view = LightView::from_bounds(&scene.light, min, max, scene.water.height)
            .map_err(|e| pass_err("light view")(&e))?;
        let basis = camera
            .basis(size.0, size.1)
            .map_err(|e| pass_err("camera")(&e))?;
        let basis_half = camera
            .basis(half_size.0, half_size.1)
            .map_err(|e| pass_err("camera")(&e))?;
        let pixel_angle = 2.0 * basis.tan_half_y / size.1 as f32;
        // The gather's cell: the pixel kernel at the distance of the middle of everything
        // traced, or the caustics map's texel on the water, whichever is wider.
        let (lo, hi) = (scene_bounds.0.min(min), scene_bounds.1.max(max));
        let distance = (0.5 * (lo + hi)).distance(basis.origin);
        let spacing = view.texel_side(map_size, scene.water.height);
        Ok(Self {
            pixel_angle,
            caustics_cell: caustics_gather::cell_size(
                pixel_angle,
                distance,
                spacing,
                MAX_CAUSTICS_CELL,
            ),
            view,
            basis,
            basis_half,
            camera_in_water: point_in_water(grid, &scene.water, basis.origin),
            grid_layout: WaterGridLayout::of(&scene.water, grid),
            water_top: max,
        })
    }
}

/// The G-buffers' camera of a scene camera (y up).
pub(crate) fn pinhole(camera: &caustics_core::scene::Camera) -> PinholeCamera {
    PinholeCamera {
        position: camera.position,
        look_at: camera.look_at,
        up: Vec3::Y,
        fov_y_deg: camera.fov_y_deg,
    }
}

/// The frame's settings that follow from the scene, the render settings and the frame's
/// plan: which way each layer is made, the IORs and media the passes use.
pub(crate) struct FrameParams {
    pub(crate) light: LightDesc,
    pub(crate) texel_flux: TexelFlux,
    pub(crate) sigma_t: Vec3,
    /// The medium the beams scatter in: the scene's (a constant phase when broken).
    pub(crate) beam_medium: Medium,
    /// The splat's flux, not divided by the pixel footprint (a breakage).
    pub(crate) no_footprint: bool,
    /// The direct light's declaration leaves out the light visibility it reads (a
    /// breakage, which the frame graph's audit must catch).
    pub(crate) undeclared_read: bool,
    /// The water's IOR per channel, which step 3 refracts with.
    pub(crate) ior: Vec3,
    /// caustics-reference's camera paths: channel 0's IOR, or under dispersion the green
    /// channel's, the branch its G-buffer follows.
    pub(crate) camera_ior: f32,
    /// Step 1 and the beams: one refracted mesh per channel under dispersion.
    pub(crate) beam_ior: Vec3,
    pub(crate) denoise: bool,
    pub(crate) beam_camera: BeamCamera,
    /// The straight half view, which the upsamples reproject into.
    pub(crate) low_camera: LowCamera,
    /// Steps 4-6 in compute over a generated grid, and the branch: a camera above the
    /// water's refracted rays, or (`UnderwaterBeams::Gather`) a camera in the water's eye
    /// rays and their mirror branch; `None` draws the hulls along straight eye rays.
    pub(crate) gather: Option<(WaterGridLayout, GatherBranch)>,
    /// With the hulls, a camera in the water over a generated grid also sees the medium in
    /// the water's mirror image, gathered along the reflected rays.
    pub(crate) mirror: Option<WaterGridLayout>,
    /// Step 5's one-bounce beams, with `[render] bounce`, for the hulls only (the gather's
    /// candidate beams come from the water grid, which a beam off the floor does not map
    /// to).
    pub(crate) bounce_beams: bool,
    /// The gathers at half resolution (`GatherResolution::Half`).
    pub(crate) half_gather: bool,
}

impl FrameParams {
    pub(crate) fn new(
        scene: &Scene,
        settings: &GpuRenderSettings,
        plan: &FramePlan,
        map_size: u32,
        hulls_below: bool,
    ) -> Self {
        let medium = scene.medium;
        let ior = scene.water.ior;
        let dispersive = ior.x != ior.y || ior.y != ior.z;
        let camera_ior = if dispersive { ior.y } else { ior.x };
        let half = &plan.basis_half;
        let in_water = plan.camera_in_water;
        let no_mirror = settings.broken(Breakage::NoMirrorVolumetrics);
        let gather = match (plan.grid_layout, in_water) {
            (Some(layout), false) if !settings.broken(Breakage::StraightBeamsAbove) => {
                Some((layout, GatherBranch::Refracted))
            }
            (Some(layout), true) if !hulls_below => Some((
                layout,
                GatherBranch::Underwater {
                    camera: plan.basis,
                    mirror: !no_mirror,
                },
            )),
            _ => None,
        };
        Self {
            light: LightDesc::from_light(&scene.light),
            texel_flux: TexelFlux::from_view(&plan.view, map_size),
            sigma_t: medium.extinction(),
            beam_medium: match settings.broken(Breakage::ConstantPhase) {
                true => Medium {
                    phase: PhaseFunction::Isotropic,
                    ..medium
                },
                false => medium,
            },
            no_footprint: settings.broken(Breakage::NoFootprint),
            undeclared_read: settings.broken(Breakage::UndeclaredRead),
            ior,
            camera_ior,
            beam_ior: match settings.broken(Breakage::MonochromeBeams) {
                true => Vec3::splat(camera_ior),
                false => ior,
            },
            denoise: settings.denoise,
            beam_camera: beam_camera(half),
            low_camera: LowCamera {
                origin: half.origin,
                right: half.right,
                up: half.up,
                tan_half_y: half.tan_half_y,
                aspect: half.aspect,
            },
            gather,
            mirror: plan
                .grid_layout
                .filter(|_| in_water && gather.is_none() && !no_mirror),
            bounce_beams: scene.render.bounce
                && gather.is_none()
                && !settings.broken(Breakage::NoBounceBeams),
            half_gather: settings.gather_resolution == GatherResolution::Half,
        }
    }
}

/// True when `p` is in the water body, as caustics-reference's `FrameScene::in_water`
/// decides: inside the water rectangle and below the surface straight above it (the first
/// water triangle over `p` in xz, found by a scan: once per frame, for the camera).
pub(crate) fn point_in_water(
    grid: &water::WaterGrid,
    desc: &caustics_core::scene::Water,
    p: Vec3,
) -> bool {
    let half = desc.size * 0.5;
    let (lo, hi) = (desc.center - half, desc.center + half);
    let q = Vec2::new(p.x, p.z);
    if q.x < lo.x || q.x > hi.x || q.y < lo.y || q.y > hi.y {
        return false;
    }
    let mut above = f32::INFINITY;
    for t in 0..grid.triangle_count() {
        let [a, b, c] = grid.triangle(t);
        let (a2, b2, c2) = (
            Vec2::new(a.x, a.z),
            Vec2::new(b.x, b.z),
            Vec2::new(c.x, c.z),
        );
        let cross = |u: Vec2, v: Vec2| u.x * v.y - u.y * v.x;
        let area = cross(b2 - a2, c2 - a2);
        if area.abs() < 1e-12 {
            continue;
        }
        let u = cross(q - a2, c2 - a2) / area;
        let v = cross(b2 - a2, q - a2) / area;
        if u < 0.0 || v < 0.0 || u + v > 1.0 {
            continue;
        }
        let y = a.y + u * (b.y - a.y) + v * (c.y - a.y);
        if y >= p.y {
            above = above.min(y);
        }
    }
    above.is_finite()
}

/// The beam pass's camera: a Vulkan perspective of the G-buffer's pinhole (depth 0..1,
/// pixel row 0 at NDC y = -1 looking along the basis' `up`, as `CameraBasis::pixel_direction`).
pub(crate) fn beam_camera(b: &CameraBasis) -> BeamCamera {
    let (near, far) = (0.01f32, 1.0e4f32);
    let a = far / (far - near);
    let sx = b.right / (b.tan_half_y * b.aspect);
    let sy = -b.up / b.tan_half_y;
    // Rows of the projection times the rotation into the camera frame.
    let rows = Mat4::from_cols(
        sx.extend(0.0),
        sy.extend(0.0),
        (b.forward * a).extend(-a * near),
        b.forward.extend(0.0),
    );
    BeamCamera {
        position: b.origin,
        view_proj: rows.transpose() * Mat4::from_translation(-b.origin),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use caustics_trace::TraceChoice;

    fn params(scene: &Scene, camera: &str, breakage: Option<Breakage>) -> (bool, FrameParams) {
        params_with(scene, camera, breakage, true)
    }

    fn params_with(
        scene: &Scene,
        camera: &str,
        breakage: Option<Breakage>,
        hulls_below: bool,
    ) -> (bool, FrameParams) {
        let c = scene
            .camera_named(camera)
            .expect("the default scene has the preset");
        let camera = PinholeCamera {
            position: c.position,
            look_at: c.look_at,
            up: Vec3::Y,
            fov_y_deg: c.fov_y_deg,
        };
        let settings = GpuRenderSettings {
            width: 32,
            height: 18,
            caustics_map: 64,
            max_tessellation: 8,
            denoise: true,
            trace: TraceChoice::Auto,
            underwater_beams: UnderwaterBeams::Auto,
            gather_resolution: GatherResolution::Half,
            surface_caustics: SurfaceCaustics::Gather,
            caustics_map_method: CausticsMapMethod::Auto,
            layer_images: false,
            breakage,
        };
        let grid = water::generate(&scene.water, 0.0);
        let plan = FramePlan::new(
            scene,
            &camera,
            (32, 18),
            (16, 9),
            &grid,
            (Vec3::ZERO, Vec3::ONE),
            64,
        )
        .expect("a plan");
        (
            plan.camera_in_water,
            FrameParams::new(scene, &settings, &plan, 64, hulls_below),
        )
    }

    #[test]
    fn each_view_makes_its_volumetrics_its_own_way() {
        let mut scene = Scene::builtin_default();
        scene.render.bounce = true;
        // Above the water: the gather along the refracted rays, which cannot see one-bounce
        // beams, and no mirror gather (air in the mirror image).
        let (in_water, above) = params(&scene, "above", None);
        assert!(!in_water);
        assert!(above.gather.is_some() && above.mirror.is_none() && !above.bounce_beams);
        // In the water: the hulls with their one-bounce beams, plus the mirror gather.
        let (in_water, below) = params(&scene, "below", None);
        assert!(in_water);
        assert!(below.gather.is_none() && below.mirror.is_some() && below.bounce_beams);
        // Each breakage takes away the part it names, and only that.
        let (_, straight) = params(&scene, "above", Some(Breakage::StraightBeamsAbove));
        assert!(straight.gather.is_none() && straight.mirror.is_none() && straight.bounce_beams);
        let (_, no_mirror) = params(&scene, "below", Some(Breakage::NoMirrorVolumetrics));
        assert!(no_mirror.mirror.is_none() && no_mirror.bounce_beams);
        let (_, no_bounce) = params(&scene, "below", Some(Breakage::NoBounceBeams));
        assert!(no_bounce.mirror.is_some() && !no_bounce.bounce_beams);
        // In the water without the hulls: one gather of the eye rays and their mirror branch,
        // no separate mirror pass, no one-bounce beams.
        let (_, gathered) = params_with(&scene, "below", None, false);
        let Some((_, GatherBranch::Underwater { camera, mirror })) = gathered.gather else {
            panic!("a camera in the water without the hulls gathers its eye rays");
        };
        assert!(mirror && gathered.mirror.is_none() && !gathered.bounce_beams);
        assert_eq!(camera.forward, {
            let c = scene.camera_named("below").unwrap();
            (c.look_at - c.position).normalize()
        });
        let (_, gathered) =
            params_with(&scene, "below", Some(Breakage::NoMirrorVolumetrics), false);
        assert!(matches!(
            gathered.gather,
            Some((_, GatherBranch::Underwater { mirror: false, .. }))
        ));
        // Above the water the choice changes nothing.
        let (_, above_gathered) = params_with(&scene, "above", None, false);
        assert!(matches!(
            above_gathered.gather,
            Some((_, GatherBranch::Refracted))
        ));
        scene.render.bounce = false;
        assert!(!params(&scene, "below", None).1.bounce_beams);
    }

    #[test]
    fn dispersion_refracts_the_beams_per_channel_and_the_camera_in_green() {
        let mut scene = Scene::builtin_default();
        let (_, plain) = params(&scene, "above", None);
        assert_eq!(plain.camera_ior, scene.water.ior.x);
        scene.water.ior = Vec3::new(1.33, 1.34, 1.35);
        let (_, split) = params(&scene, "above", None);
        assert_eq!(split.camera_ior, 1.34);
        assert_eq!(split.beam_ior, scene.water.ior);
        assert_eq!(split.ior, scene.water.ior);
        let (_, mono) = params(&scene, "above", Some(Breakage::MonochromeBeams));
        assert_eq!(mono.beam_ior, Vec3::splat(1.34));
        assert_eq!(
            mono.ior, scene.water.ior,
            "step 3 still splits the channels"
        );
    }

    /// The plan of the default scene's preset `camera` at `size` with a `map`-texel map.
    fn default_plan(camera: &str, size: (u32, u32), map: u32) -> (Scene, FramePlan) {
        let scene = Scene::builtin_default();
        let grid = water::generate(&scene.water, 0.0);
        let c = scene
            .camera_named(camera)
            .expect("the default scene has the preset");
        let half = (size.0.div_ceil(2), size.1.div_ceil(2));
        // The pool's walls and floor, as the traced objects' bounds.
        let bounds = (Vec3::new(-4.3, -2.5, -4.3), Vec3::new(4.3, 0.6, 4.3));
        let plan = FramePlan::new(&scene, &pinhole(c), size, half, &grid, bounds, map)
            .expect("the default scene's plan");
        (scene, plan)
    }

    #[test]
    fn the_plan_puts_each_preset_on_its_side_of_the_water() {
        for (camera, in_water) in [("above", false), ("below", true)] {
            let (scene, plan) = default_plan(camera, (480, 270), 2048);
            assert_eq!(plan.camera_in_water, in_water, "{camera}");
            assert!(plan.grid_layout.is_some(), "the FFT ocean is a grid");
            let c = scene.camera_named(camera).unwrap();
            let expected = 2.0 * (0.5 * c.fov_y_deg.to_radians()).tan() / 270.0;
            assert!(
                (plan.pixel_angle - expected).abs() < 1e-5 * expected,
                "{camera}: pixel angle {} for {expected}",
                plan.pixel_angle
            );
        }
    }

    #[test]
    fn the_gathers_cell_follows_the_pixel_or_the_maps_texel_whichever_is_wider() {
        let texel = |plan: &FramePlan, map| plan.view.texel_side(map, 0.0);
        // At the default size and map the pixel's kernel (some 4 cm at 9 m) is wider than
        // the photons' footprints (1.5 texels of 4 mm).
        let (_, fine) = default_plan("above", (480, 270), 2048);
        assert!(fine.caustics_cell > caustics_gather::FOOTPRINT_RADIUS * texel(&fine, 2048));
        assert!(
            (0.02..0.08).contains(&fine.caustics_cell),
            "{}",
            fine.caustics_cell
        );
        // Twice the rows, half the pixel: the cell halves with it.
        let (_, sharp) = default_plan("above", (960, 540), 2048);
        let ratio = sharp.caustics_cell / fine.caustics_cell;
        assert!(
            (ratio - 0.5).abs() < 1e-3,
            "cell ratio {ratio} for twice the rows"
        );
        // A coarse map: the photons' footprints set the cell.
        let (_, coarse) = default_plan("above", (480, 270), 64);
        let footprint = caustics_gather::FOOTPRINT_RADIUS * texel(&coarse, 64);
        assert!(footprint > fine.caustics_cell && footprint < MAX_CAUSTICS_CELL);
        assert!((coarse.caustics_cell - footprint).abs() < 1e-6 * footprint);
        // Coarser still: capped, the kernels then reach over more cells.
        let (_, capped) = default_plan("above", (480, 270), 16);
        assert_eq!(capped.caustics_cell, MAX_CAUSTICS_CELL);
    }

    #[test]
    fn a_point_is_in_the_water_below_the_surface_over_it_and_inside_the_rectangle() {
        let scene = Scene::builtin_default();
        let grid = water::generate(&scene.water, 0.0);
        let inside = |p: Vec3| point_in_water(&grid, &scene.water, p);
        // The FFT waves stay within a few centimetres of the water line.
        assert!(inside(Vec3::new(0.3, -0.5, -0.7)));
        assert!(
            inside(Vec3::new(0.3, -2.4, 3.9)),
            "near the floor and a wall"
        );
        assert!(!inside(Vec3::new(0.3, 0.5, -0.7)), "above the surface");
        assert!(
            !inside(Vec3::new(4.5, -0.5, 0.0)),
            "outside the water rectangle"
        );
        assert!(
            !inside(Vec3::new(0.0, -0.5, -4.5)),
            "outside the water rectangle"
        );
    }
}
