//! The GPU frame (`GpuRenderer`, every pass of the seven steps) against the CPU reference
//! renderer, scene file by scene file, layer by layer: the surface-caustics radiance and the
//! volumetric radiance are compared separately with the 8x8-block mean relative error of
//! `common::block_error` (its doc comment states the metric), over the pixels where both
//! renderers see the same surface along the camera path, refracted or mirrored at the water
//! (`common::same_surface_mask`). The volumetric layer's contrast is compared too
//! ([`CONTRAST_TOLERANCE`]): light that the beams focus or spread within a block leaves the
//! block means alone.
//!
//! Settings of every comparison: 128x72 pixels, frame time 0, reference seed 1 with 10^6
//! photons and 4 camera samples per pixel, reflected caustics as the scene says and the
//! diffuse bounce off in both (`common::reference`), GPU caustics map 256^2 and otherwise the
//! scene's `[render]` settings, denoise on: the image users get, at every pixel where both
//! renderers see the same surface (the surface caustics are gathered at every such point).
//! Every number quoted below was measured on lavapipe with these settings; where a doc says
//! "with the splat", the number is the seed's splat path's with denoise off and the pixels
//! the straight view did not see left out, as these cases compared it before the gather.
//!
//! What the GPU frame leaves out today (docs/limitations.md), and how the cases deal with
//! it:
//! - The beams cap the compression ratio at `MAX_COMPRESSION` where the waves focus sharply,
//!   and the reference spreads its foci over its fluence grid's cells: the volumetric
//!   tolerances of the wavy cases leave room for that (each case's doc comment says how
//!   much). Earlier gaps that the cases measured (straight eye rays from above, beams from
//!   shadowed water, light lost past foci, no medium in the mirror image from below, hulls
//!   not ended at the surfaces seen) are closed; their doc comments give the errors before.
//!
//! Negative controls: each `Breakage` of one pass must fail the comparison of its layer on
//! the `waves_below` scene, which shows that the tolerances below can catch a broken pass;
//! beams of one IOR for all channels (`Breakage::MonochromeBeams`) must fail the dispersion
//! case's per-channel check ([`SPLIT_CORRELATION`]).
//!
//! `FRAME_REFERENCE_DUMP=<folder>` writes each comparison's layers as PNGs there and prints
//! their block errors (`common::dump`), to see which pixels make an error.

mod common;

use caustics_core::image::ImageRgb;
use caustics_frame::{Breakage, GpuFrameError, UnderwaterBeams};
use common::*;

/// Largest mean block error of each layer that a case accepts.
#[derive(Clone, Copy, Debug)]
struct Tolerance {
    surface: f32,
    volumetric: f32,
}

/// One comparison: a scene file, a camera preset and the tolerances.
#[derive(Clone, Copy, Debug)]
struct Case {
    scene: &'static str,
    camera: &'static str,
    tolerance: Tolerance,
}

/// Two crossing waves over an open floor, from under the water: every step of the method
/// shows and nothing the GPU frame leaves out matters, so this is the case of the negative
/// controls.
///
/// Measured: surface 0.030 (0.037 at a 128^2 map, 0.029 at 512^2, 0.0285 at 1024^2: the
/// map's part is under 0.01 at 256^2, the rest is the half-resolution splat against the
/// reference's tent filter at the floor's caustic lines); reference seed 1 against seed 2:
/// 0.0004. Volumetric 0.015 (GPU over reference 0.994 in all; the beams do not use the map;
/// 0.025 and 0.981 while the compression ratio was capped at 4 rather than 16,
/// `MAX_COMPRESSION`); seed to seed 0.024 (only one photon in four splats its beams). Before
/// the hulls followed the rays past the waves' foci it was 0.079 (0.914), a deficit that grew
/// with the waves' focusing: with the amplitudes scaled by 0 the error was 0.011 (0.998), by
/// 0.25 0.011 (0.999), by 2 0.30 (0.667); by 2 it is now 0.040 (0.957; 0.095 and 0.884 with
/// the cap at 4). The breakages measure: compression ratio ignored 0.217 (and the contrast
/// of [`CONTRAST_TOLERANCE`]), constant phase 4.4, beams twice 0.93, splat without footprint
/// 0.99 (surface).
///
/// Since the world-space gather (denoise on, every same-surface pixel) this case measures
/// surface 0.0119 (worst block 0.11), volumetric 0.0147; the measurements above are the splat
/// path's, as the case compared it before.
const WAVES_BELOW: Case = Case {
    scene: "waves_below",
    camera: "default",
    tolerance: Tolerance {
        surface: 0.03,
        volumetric: 0.15,
    },
};

/// Flat water, a plank between the water and the floor, from under the water between them.
/// Measured: surface 0.029 (the shadow's edges at half resolution), volumetric 0.018;
/// reference seed to seed 0.0009 and 0.014.
///
/// Since the world-space gather (denoise on, every same-surface pixel) this case measures
/// surface 0.0247, volumetric 0.0176; the measurements above are the splat path's, as the case
/// compared it before.
const THIN_OCCLUDER_BELOW: Case = Case {
    scene: "thin_occluder",
    camera: "below",
    tolerance: Tolerance {
        surface: 0.05,
        volumetric: 0.05,
    },
};

/// Per-channel IOR over a deep floor in a grey medium, from under the water. Measured:
/// surface 0.046 (worst block 0.68 at the floor's far edge); seed to seed 0.0007. The blocks
/// do not see the fringes (without dispersion the GPU measures 0.050), so
/// [`dispersion_from_below_matches_the_reference`] checks their colour too. Volumetric 0.052
/// (worst block 0.15; seed to seed 0.006; GPU over reference 0.943 in all, R : B sums 1.0035
/// against the reference's 1.0005), the same with one IOR for every channel (0.052,
/// `Breakage::MonochromeBeams`); 0.017 since the compression ratio's cap is 16
/// (`MAX_COMPRESSION`; it was 4). Before the hulls followed the rays past the waves' foci (the
/// short wave focuses about 2.5 m down, above this floor) it was 0.213, 21 % too dark, blue,
/// whose beams focus shallowest, most (R : B 1.016). From here the per-channel beams cannot
/// be held to the reference: its red-blue layout is photon noise at this resolution
/// ([`ChannelSplit`] correlation of seeds 1 and 2: -0.17), so [`DISPERSION_ABOVE`] checks
/// it, and caustics-raster's beams tests hold each channel's hull draw to that channel's mesh
/// drawn alone. The volumetric tolerance is [`WAVES_BELOW`]'s.
///
/// Since the world-space gather (denoise on, every same-surface pixel) this case measures
/// surface 0.0232, volumetric 0.0173; the measurements above are the splat path's, as the case
/// compared it before.
const DISPERSION_BELOW: Case = Case {
    scene: "dispersion",
    camera: "below",
    tolerance: Tolerance {
        surface: 0.06,
        volumetric: 0.15,
    },
};

/// The dispersion scene's `above` preset, looking almost straight down through the waves
/// (every camera ray crosses the surface, and the straight view sees the floor points the
/// refracted rays reach; the default view also sees the floor through the water body's open
/// side, where the reference splats no surface caustics): the beams gathered along the
/// refracted camera rays (`BeamGather`), one pass per channel from that channel's refracted
/// mesh. Measured: volumetric 0.0069 (worst block 0.038; seed to seed 0.003; 0.012 with one
/// IOR for every channel: the block means hardly see the per-channel shafts, which
/// [`SPLIT_CORRELATION`] checks; 0.025 while the compression ratio was capped at 4 rather
/// than 16, `MAX_COMPRESSION`: the short waves focus sharply); surface 0.078 (worst block 1.09 at the floor's right edge;
/// seed to seed 0.016; 1.6 % of the pixels left out): the caustics seen through the waves
/// are gathered by reprojection from the straight half-resolution view, which shows as a
/// sawtooth along the caustic lines. Tolerances: volumetric about three times the measured
/// error (five seed-to-seed noises above it), surface [`DEFAULT_ABOVE`]'s.
///
/// Since the world-space gather (denoise on, every same-surface pixel) this case measures
/// surface 0.0386 (worst block 1.13, the floor's right edge), volumetric 0.0069; the
/// measurements above are the splat path's, as the case compared it before.
const DISPERSION_ABOVE: Case = Case {
    scene: "dispersion",
    camera: "above",
    tolerance: Tolerance {
        surface: 0.08,
        volumetric: 0.02,
    },
};

/// `tests/scenes/ripples.toml` from above: two drops' rings on still water over an open
/// floor (`[[water.ripple]]`), both renderers on the same rippled grid. Measured: surface
/// 0.0008 (worst block 0.0047), volumetric 0.0086 (worst 0.0126). The block means average
/// the rings' bright and dark bands, so `tests/ripples.rs` checks where the rings change
/// the caustics per pixel. Tolerances: about three times the measured error.
const RIPPLES_ABOVE: Case = Case {
    scene: "ripples",
    camera: "default",
    tolerance: Tolerance {
        surface: 0.003,
        volumetric: 0.03,
    },
};

/// `tests/scenes/spot.toml`'s `below` preset: a spot 3 m above waves, from under the water at
/// the pool's edge. Measured: surface 0.011 (0.024 at a 128^2 map, 0.0070 at 512^2, 0.0063
/// at 1024^2), volumetric 0.0078 (0.0092 with the compression ratio capped at 4 rather than
/// 16, `MAX_COMPRESSION`; 0.036 before the hulls followed the rays past the waves'
/// foci); seed to seed 0.0003 and 0.0041. Tolerances as
/// [`WAVES_BELOW`]'s, whose error sources (half-resolution splat at caustic lines, beams
/// through foci) it shares.
///
/// Since the world-space gather (denoise on, every same-surface pixel) this case measures
/// surface 0.0073, volumetric 0.0078; the measurements above are the splat path's, as the case
/// compared it before.
const SPOT_BELOW: Case = Case {
    scene: "spot",
    camera: "below",
    tolerance: WAVES_BELOW.tolerance,
};

/// The default scene's `below` preset, which looks up at the water's mirror image of the
/// pool as well as across the floor. Surface measured 0.163 over 140 blocks (worst 2.9): the
/// pillars' narrow faces and shadows at half resolution, where the splat's depth tolerance
/// lands the light of a lit face on the unlit one beside it; seed to seed 0.023 (the mirror
/// image through the waves is noisy with 4 camera samples). Volumetric measured 0.020 (worst
/// block 0.092); seed to seed about 0.02. It was 0.040 (worst block 0.17) while the
/// compression ratio was capped at 4 rather than 16 (`MAX_COMPRESSION`). It was 0.99 before step 1 culled the water under the
/// walls' shadow, 0.23 (worst block 0.50) before the medium in the mirror image was gathered
/// along the reflected rays, 0.185 before the hulls followed the rays past the waves' foci,
/// where clipping by the folded hulls lost the light (on `waves_below` 8.6 % at full wave
/// height, the default ocean focuses harder), and 0.059 (worst block 0.66) before the hulls'
/// eye rays ended at the surface the straight view sees (the pillars' silhouettes). The
/// tolerance leaves 0.04, twice the seed-to-seed noise, above the measurement; the negative
/// controls run on [`WAVES_BELOW`].
///
/// Since the world-space gather (denoise on, every same-surface pixel) this case measures
/// surface 0.0643 (worst block 0.65), volumetric 0.0203; the measurements above are the splat
/// path's, as the case compared it before.
const DEFAULT_BELOW: Case = Case {
    scene: "default",
    camera: "below",
    tolerance: Tolerance {
        surface: 0.13,
        volumetric: 0.06,
    },
};

/// The default scene's `above` preset: the floor and walls through the waves and the walls
/// above the water. Surface measured 0.108 over 90 blocks (worst 1.3, at the far corner's
/// rim, where the reflected caustics' half-resolution splat meets the wall's top edge); seed
/// to seed 0.037 (the floor through the waves, 4 camera samples). Before the reference
/// traced reflected caustics as the GPU does for this scene, 0.213. Volumetric measured
/// 0.030 (worst block 0.20; contrast within 1 %; 0.028 with the compression ratio capped at
/// 4 rather than 16, `MAX_COMPRESSION`) since the gather follows each beam's rays
/// past its foci as the hulls do (`beam_radiance`; 0.044 while it clipped the pieces cut at
/// the foci by planes, which overlapped; 0.66 while the eye rays were straight: the bound
/// fails that by far); the tolerance is [`WAVES_BELOW`]'s.
///
/// Since the world-space gather (denoise on, every same-surface pixel) this case measures
/// surface 0.0472 (worst block 0.51), volumetric 0.0292; the measurements above are the splat
/// path's, as the case compared it before.
const DEFAULT_ABOVE: Case = Case {
    scene: "default",
    camera: "above",
    tolerance: Tolerance {
        surface: 0.10,
        volumetric: 0.15,
    },
};

/// Largest relative difference between the GPU's and the reference's volumetric contrast
/// (`common::contrast` over 2x2 cells: finer than the blocks, coarse enough that the
/// reference's photon noise adds little). The compression ratio moves light between the
/// pixels of a block (beams narrowed at foci, widened after them), which the block means
/// hardly see. Measured, GPU against reference: waves 0.299 against 0.311 (-4 %; the
/// reference's seed 2 measures 0.307; -13 % before the hulls followed the rays past foci),
/// spot 0.529 against 0.529, thin occluder 0.304 against 0.317 (-4 %); with the compression
/// ratio ignored the waves measure 0.218 (-30 %).
const CONTRAST_TOLERANCE: f32 = 0.2;

/// Side of the cells of the volumetric contrast.
const CONTRAST_CELL: u32 = 2;

/// The block errors of both layers.
#[derive(Clone, Debug)]
struct Errors {
    surface: BlockError,
    volumetric: BlockError,
    /// `common::chroma` of the surface-caustics layer: GPU, reference.
    surface_chroma: [f32; 2],
    /// `common::contrast` of the volumetric layer: GPU, reference.
    volumetric_contrast: [f32; 2],
    /// `ChannelSplit` of the volumetric layer: GPU, reference.
    volumetric_split: [ChannelSplit; 2],
}

impl Errors {
    /// The GPU's volumetric contrast relative to the reference's, minus 1 (0 where the
    /// reference has no volumetric light).
    fn contrast_difference(&self) -> f32 {
        let [gpu, reference] = self.volumetric_contrast;
        if reference > 0.0 {
            gpu / reference - 1.0
        } else {
            0.0
        }
    }
}

/// Renders `case` on the GPU (with a caustics map of `map`^2 and `breakage`) and with the
/// reference renderer, and measures both layers.
fn compare(case: &Case, map: u32, breakage: Option<Breakage>) -> Result<Errors, GpuFrameError> {
    compare_with(case, map, breakage, UnderwaterBeams::Auto)
}

/// [`compare`] with a camera in the water's volumetrics made as `underwater`.
fn compare_with(
    case: &Case,
    map: u32,
    breakage: Option<Breakage>,
    underwater: UnderwaterBeams,
) -> Result<Errors, GpuFrameError> {
    let mut scene = load_scene(case.scene);
    scene.render.bounce = false;
    let camera = camera(&scene, case.camera);
    let gpu = render_gpu_underwater(&scene, &camera, map, breakage, &[], underwater)?.images;
    let reference = reference(case.scene, case.camera, PHOTONS);
    let mask = same_surface_mask(&gpu, &reference);
    let surface_mask = &mask;
    let name = format!(
        "{}-{}-{map}{}{}",
        case.scene,
        case.camera,
        breakage.map_or(String::new(), |b| format!("-{b:?}")),
        match underwater {
            UnderwaterBeams::Gather => "-gathered",
            _ => "",
        }
    );
    let (gs, rs) = (&gpu.surface_caustics, &reference.surface_caustics);
    dump(&format!("{name}-surface"), gs, rs, surface_mask);
    let (gv, rv) = (&gpu.volumetric, &reference.volumetric);
    dump(&format!("{name}-volumetric"), gv, rv, &mask);
    dump(
        &format!("{name}-beauty"),
        &gpu.beauty,
        &reference.beauty,
        &mask,
    );
    let depth = |d: &[f32]| ImageRgb {
        width: WIDTH,
        height: HEIGHT,
        pixels: d
            .iter()
            .map(|&d| glam::Vec3::splat(if d.is_finite() { d } else { 0.0 }))
            .collect(),
    };
    let (gd, rd) = (depth(&gpu.depth), depth(&reference.depth.pixels));
    dump(&format!("{name}-depth"), &gd, &rd, &mask);
    let errors = Errors {
        surface: block_error(gs, rs, surface_mask),
        volumetric: block_error(gv, rv, &mask),
        surface_chroma: [chroma(gs, surface_mask), chroma(rs, surface_mask)],
        volumetric_contrast: [
            contrast(gv, &mask, CONTRAST_CELL),
            contrast(rv, &mask, CONTRAST_CELL),
        ],
        volumetric_split: [
            ChannelSplit::of(gv, &mask, CONTRAST_CELL),
            ChannelSplit::of(rv, &mask, CONTRAST_CELL),
        ],
    };
    let [gc, rc] = errors.volumetric_contrast;
    let [gs, rs] = &errors.volumetric_split;
    eprintln!(
        "{}:{} map {map}^2{}: surface {} (tolerance {}); volumetric {} (tolerance {}), \
         contrast {gc:.4} against {rc:.4} ({:+.3}, tolerance {CONTRAST_TOLERANCE}), red-blue \
         split {:.5} against {:.5} (correlation {:.3})",
        case.scene,
        case.camera,
        breakage.map_or(String::new(), |b| format!(", broken: {b:?}")),
        errors.surface,
        case.tolerance.surface,
        errors.volumetric,
        case.tolerance.volumetric,
        errors.contrast_difference(),
        gs.chroma(),
        rs.chroma(),
        gs.correlation(rs),
    );
    Ok(errors)
}

/// Renders `case` with both renderers, asserts both layers and the volumetric contrast are
/// within its tolerances and returns the errors.
fn check_scene(case: &Case) -> Errors {
    check_scene_with(case, UnderwaterBeams::Auto)
}

/// [`check_scene`] with a camera in the water's volumetrics made as `underwater`.
fn check_scene_with(case: &Case, underwater: UnderwaterBeams) -> Errors {
    let e = compare_with(case, MAP, None, underwater)
        .unwrap_or_else(|e| panic!("{}:{}: the GPU frame failed: {e}", case.scene, case.camera));
    let t = case.tolerance;
    assert!(
        e.surface.mean <= t.surface && e.volumetric.mean <= t.volumetric,
        "{}:{} differs from the reference: surface {} (tolerance {}), volumetric {} \
         (tolerance {})",
        case.scene,
        case.camera,
        e.surface,
        t.surface,
        e.volumetric,
        t.volumetric
    );
    assert!(
        e.contrast_difference().abs() <= CONTRAST_TOLERANCE,
        "{}:{}: the volumetric contrast differs: GPU {}, reference {} (tolerance {})",
        case.scene,
        case.camera,
        e.volumetric_contrast[0],
        e.volumetric_contrast[1],
        CONTRAST_TOLERANCE
    );
    e
}

#[test]
fn waves_from_below_match_the_reference() {
    check_scene(&WAVES_BELOW);
}

/// Every view from below with a camera in the water's volumetrics gathered in compute
/// shaders (`UnderwaterBeams::Gather`, what a device without tessellation or geometry
/// shaders gets), held to the hulls' tolerances. Measured volumetric block error, gathered
/// at the default half resolution (with the hulls): waves 0.0148 (0.015), thin occluder
/// 0.0175 (0.018), dispersion 0.0144 (0.017), spot 0.0103 (0.0078), default scene 0.0204
/// (0.020); every pixel gathered measured 0.0146, 0.0174, 0.0145, 0.0101, 0.0196. The
/// surface layer does not depend on the choice.
#[test]
fn every_view_from_below_matches_the_reference_gathered() {
    for case in [
        WAVES_BELOW,
        THIN_OCCLUDER_BELOW,
        DISPERSION_BELOW,
        SPOT_BELOW,
        DEFAULT_BELOW,
    ] {
        let e = check_scene_with(&case, UnderwaterBeams::Gather);
        eprintln!(
            "{}:{} gathered: volumetric {}, surface {}",
            case.scene, case.camera, e.volumetric, e.surface
        );
    }
}

#[test]
fn thin_occluder_from_below_matches_the_reference() {
    check_scene(&THIN_OCCLUDER_BELOW);
}

/// Largest relative difference of the surface layer's `chroma` in the dispersion case.
/// Measured: the GPU's 0.0239 against the reference's 0.0232 at a 256^2 map (before the
/// scene had its medium 0.0236 against 0.0230, and 0.0377 at 128^2, where texel aliasing
/// adds colour noise, 0.0171 at 512^2); the reference's seeds 1 and 2 agree to 1e-4;
/// without dispersion the GPU measures 0.
const CHROMA_TOLERANCE: f32 = 0.5;

/// The dispersion case matches block by block, and its fringes are as coloured as the
/// reference's.
#[test]
fn dispersion_from_below_matches_the_reference() {
    let [gpu, reference] = check_scene(&DISPERSION_BELOW).surface_chroma;
    assert!(
        (gpu / reference - 1.0).abs() < CHROMA_TOLERANCE,
        "dispersion fringes: the GPU's surface caustics have colour contrast {gpu}, the \
         reference's {reference}"
    );
}

/// Smallest correlation of the GPU's volumetric red-blue layout with the reference's
/// (`ChannelSplit` over 2x2 cells, each channel over its mean, so the per-channel Fresnel
/// and `(n_air / n_water)^2` factors of the camera rays cancel and what is left is where
/// each channel's beams put their light) in the dispersion case from above, and the largest
/// relative difference of its chroma. Measured: correlation 0.81 (reference seeds 1 and 2
/// against each other: 0.97, so the reference's layout is the dispersion's and not its
/// noise), chroma 0.00528 against the reference's 0.00501 (+5 %; seed to seed 0.4 %; 0.71
/// and -5 % with the compression ratio capped at 4 rather than 16); with
/// one IOR for every channel (`Breakage::MonochromeBeams`, the beams before they were made
/// per channel) 0 and 0, and red and blue swapped would correlate negatively. From below
/// the reference's layout is noise ([`DISPERSION_BELOW`]).
const SPLIT_CORRELATION: f32 = 0.4;
/// See [`SPLIT_CORRELATION`].
const SPLIT_CHROMA_TOLERANCE: f32 = 0.3;

/// Whether the dispersion case's volumetric red-blue layout matches the reference's; the
/// reason when not.
fn split_matches(e: &Errors) -> Result<(), String> {
    let [gpu, reference] = &e.volumetric_split;
    let correlation = gpu.correlation(reference);
    let chroma = gpu.chroma() / reference.chroma() - 1.0;
    if correlation < SPLIT_CORRELATION || chroma.abs() > SPLIT_CHROMA_TOLERANCE {
        return Err(format!(
            "the volumetric layer's red-blue layout correlates {correlation:.3} with the \
             reference's (at least {SPLIT_CORRELATION}), chroma {:.5} against {:.5} ({chroma:+.3}, \
             tolerance {SPLIT_CHROMA_TOLERANCE})",
            gpu.chroma(),
            reference.chroma()
        ));
    }
    Ok(())
}

/// The dispersion case from above: both layers block by block, and the light shafts'
/// per-channel layout (each channel's beams from its own refracted mesh) as the reference's.
#[test]
fn dispersion_from_above_matches_the_reference() {
    let e = check_scene(&DISPERSION_ABOVE);
    split_matches(&e).unwrap_or_else(|why| panic!("dispersion from above: {why}"));
}

/// Beams of one IOR for all channels leave the volumetric layer without dispersion, which
/// the per-channel check must see.
#[test]
fn beams_of_one_ior_fail_the_dispersion_check() {
    let e = compare(&DISPERSION_ABOVE, MAP, Some(Breakage::MonochromeBeams))
        .expect("the broken frame renders");
    assert!(
        split_matches(&e).is_err(),
        "MonochromeBeams went unnoticed: red-blue correlation {}, chroma {}",
        e.volumetric_split[0].correlation(&e.volumetric_split[1]),
        e.volumetric_split[0].chroma()
    );
}

/// The default scene from below: the surface caustics (the water's mirror image of the pool
/// included) and the volumetric layer, now that step 1 culls the water the walls shadow.
#[test]
fn default_scene_from_below_matches_the_reference() {
    check_scene(&DEFAULT_BELOW);
}

/// From above the water: camera rays refract and reflect at the waves in both renderers, the
/// surface caustics are gathered along the refracted rays, and the volumetric light is the
/// beams gathered along them (`BeamGather`, only the part under the water attenuated, times
/// the Fresnel transmittance).
#[test]
fn default_scene_from_above_matches_the_reference() {
    check_scene(&DEFAULT_ABOVE);
}

/// The ripples' rings on the water, from above, against the reference renderer.
#[test]
fn ripples_from_above_match_the_reference() {
    let e = check_scene(&RIPPLES_ABOVE);
    eprintln!(
        "ripples: surface {}, volumetric {}",
        e.surface, e.volumetric
    );
}

/// The spot light's pool from under the water: the cone's footprint on the floor (inverse
/// square falloff, per-texel solid angle in the splat) and its beams (`I / r^2` per beam).
#[test]
fn spot_light_from_below_matches_the_reference() {
    check_scene(&SPOT_BELOW);
}

/// A breakage must push its layer's block error past the tolerance.
fn assert_breakage_fails(breakage: Breakage, surface: bool) {
    let e = compare(&WAVES_BELOW, MAP, Some(breakage)).expect("the broken frame renders");
    let (got, tolerance, layer) = if surface {
        (e.surface, WAVES_BELOW.tolerance.surface, "surface")
    } else {
        (e.volumetric, WAVES_BELOW.tolerance.volumetric, "volumetric")
    };
    assert!(
        got.mean > tolerance,
        "{breakage:?} went unnoticed: {layer} error {got} is within the tolerance {tolerance}"
    );
}

/// Ignoring the compression ratio keeps each beam's irradiance where it should narrow or
/// widen: the light is spread more evenly (contrast 0.218 against the reference's 0.311,
/// the unbroken GPU's 0.299) and 14 % more of it in all (GPU over reference 1.116, unbroken
/// 0.981), so both the contrast and the block error (0.217 against the unbroken 0.025) see
/// it. A mask that compared the GPU's path lengths as view depths kept only the 19 blocks
/// near the view axis, where the breakage's extra light (GPU over reference 0.921 unbroken,
/// 1.017 broken, while the hulls still lost the light past foci) happened to cancel the
/// unbroken beams' deficit: block error 0.043 against 0.074 there.
#[test]
fn ignoring_the_compression_ratio_fails_the_comparison() {
    let e = compare(&WAVES_BELOW, MAP, Some(Breakage::IgnoreCompression))
        .expect("the broken frame renders");
    assert!(
        e.contrast_difference().abs() > CONTRAST_TOLERANCE,
        "IgnoreCompression went unnoticed by the volumetric contrast: GPU {}, reference {} \
         (tolerance {CONTRAST_TOLERANCE})",
        e.volumetric_contrast[0],
        e.volumetric_contrast[1]
    );
    assert_breakage_fails(Breakage::IgnoreCompression, false);
}

#[test]
fn a_constant_phase_function_fails_the_comparison() {
    assert_breakage_fails(Breakage::ConstantPhase, false);
}

#[test]
fn counting_every_beam_twice_fails_the_comparison() {
    assert_breakage_fails(Breakage::BeamsTwice, false);
}

#[test]
fn a_splat_not_divided_by_its_footprint_fails_the_comparison() {
    assert_breakage_fails(Breakage::NoFootprint, true);
}

/// Largest ratio of the spot case's surface error at a 512^2 map to that at 128^2.
/// Measured 0.0066 / 0.0102 = 0.65 with each photon's kernel its footprint's ellipse (with
/// disks as wide as the footprint's area it was 0.0070 / 0.0243 = 0.29: the coarse map's
/// stretched footprints left gaps between rows of photons that the ellipses close); the
/// reference's seed to seed 0.0003. A map whose resolution stopped mattering gives about 1.
const SPOT_CONVERGENCE: f32 = 0.8;

/// The GPU's surface caustics approach the reference as the caustics map grows: the error
/// at 512^2 is below that at 128^2 (the requirement; the beams do not use the map,
/// so only the surface layer is checked). The spot case, whose error the map dominates,
/// must lower it by a fifth at least. The waves case lowers it too little to test (0.0372 at 128^2,
/// 0.0291 at 512^2): the half-resolution splat's error at the floor's caustic lines is most
/// of it.
#[test]
fn surface_error_falls_as_the_caustics_map_grows() {
    let coarse = compare(&SPOT_BELOW, 128, None).expect("renders at 128^2");
    let fine = compare(&SPOT_BELOW, 512, None).expect("renders at 512^2");
    assert!(
        fine.surface.mean < SPOT_CONVERGENCE * coarse.surface.mean,
        "spot: surface error at 512^2 ({}) is not below {SPOT_CONVERGENCE} x that at 128^2 \
         ({})",
        fine.surface,
        coarse.surface
    );
}
