//! Dispersion: three refracted meshes drawn as one pass of three channel draws, each channel of
//! the image exactly that channel drawn from its own mesh alone, with and without bounce beams.

use caustics_core::medium::Medium;
use caustics_core::phase::PhaseFunction;
use caustics_core::scene::Light;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_raster::BeamSettings;
use glam::Vec3;

use crate::draw::{Mesh, lit_mesh_traced, render_with, upload, upload_bounce, wavy};
use crate::{FLOOR_ALBEDO, SIZE, sun};

/// What the dispersion test draws.
struct Case {
    name: &'static str,
    /// Whether the one-bounce beams are drawn too, each channel's from its own one-bounce mesh
    /// (their addresses offset as the refracted ones').
    bounce: bool,
}

const CASES: &[Case] = &[
    Case {
        name: "refracted beams",
        bounce: false,
    },
    Case {
        name: "refracted and one-bounce beams",
        bounce: true,
    },
];

/// (e) Dispersion: step 1's three refracted meshes (IORs 1.30, 1.336 and 1.40 under the
/// focusing wavy surface) drawn as one pass of three channel draws. Each channel of the
/// image must equal, bit for bit, that channel of the pass drawn from its channel's mesh
/// alone (the other draws add exact zeros to it), and the channels must differ (each
/// channel's beams are shaped by its own IOR; the medium and light are grey). Every case on a
/// context of its own.
#[test]
fn dispersion_draws_each_channel_from_its_own_mesh() {
    for case in CASES {
        dispersion_draws_each_channel_alone(case);
    }
}

fn dispersion_draws_each_channel_alone(&Case { name, bounce }: &Case) {
    let ctx = validated_context();
    let light = Light::Directional {
        direction: sun(),
        irradiance: Vec3::ONE,
    };
    let grey = Medium {
        scattering: Vec3::splat(0.08),
        absorption: Vec3::splat(0.07),
        phase: PhaseFunction::HenyeyGreenstein { g: 0.8 },
    };
    let settings = BeamSettings::new(SIZE, SIZE);
    let dispersed = lit_mesh_traced(wavy(), light, 17, Vec3::new(1.30, 1.336, 1.40), bounce);
    assert_eq!(dispersed.refracted.channels, 3, "{name}: channels");
    let draw = |m: &Mesh| {
        let b = m
            .refracted
            .bounce
            .as_ref()
            .map(|r| upload_bounce(&ctx, r, FLOOR_ALBEDO));
        render_with(
            &ctx,
            m,
            &upload(&ctx, m),
            &settings,
            &grey,
            None,
            b.as_ref(),
        )
    };
    let (image, counters) = draw(&dispersed);
    if let Some(b) = &dispersed.refracted.bounce {
        let hits = b.vertices.iter().filter(|v| v.is_hit()).count();
        assert!(
            hits * 2 > b.vertices.len(),
            "{name}: only {hits} of {} one-bounce rays hit the water",
            b.vertices.len()
        );
    }
    let mut summed = [0u32; 3];
    for c in 0..3 {
        let alone = Mesh {
            light,
            vertices: dispersed.vertices.clone(),
            indices: dispersed.indices.clone(),
            refracted: dispersed.refracted.channel(c),
        };
        let (want, n) = draw(&alone);
        for (p, (got, want)) in image.iter().zip(&want).enumerate() {
            assert_eq!(
                got[c as usize].to_bits(),
                want[c as usize].to_bits(),
                "{name}: pixel {p} channel {c}: {} drawn with the other channels, {} alone",
                got[c as usize],
                want[c as usize]
            );
        }
        summed = [summed[0] + n[0], summed[1] + n[1], summed[2] + n[2]];
    }
    assert_eq!(
        counters, summed,
        "{name}: the counters add up over the channels' draws"
    );
    let lit = image.iter().filter(|p| p[1] > 0.0).count();
    let coloured = image
        .iter()
        .filter(|p| p[1] > 0.0 && (p[0] - p[2]).abs() > 1e-3 * p[1])
        .count();
    eprintln!("{name}: {lit} lit pixels, {coloured} with red and blue 0.1 % apart");
    assert!(
        lit > 0 && coloured * 4 > lit,
        "{name}: the channels' beams hardly differ: {coloured} of {lit} lit pixels coloured"
    );
    assert_clean(ctx);
}
