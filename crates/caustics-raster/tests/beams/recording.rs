//! The draw and its finish recorded apart give the whole record's image; misordered calls are
//! errors.

use caustics_core::scene::SurfaceKind;
use caustics_gpu::Access;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_raster::{BeamPass, BeamSettings};

use crate::draw::{beam_inputs, mesh, render, upload};
use crate::{SIZE, medium};

/// `record_draw` and `finish` recorded apart give `record`'s image; misordered calls and a
/// target state the next draw cannot start from are errors.
#[test]
fn the_draw_and_its_finish_record_apart() {
    let ctx = validated_context();
    let m = mesh(SurfaceKind::Flat);
    let b = upload(&ctx, &m);
    let settings = BeamSettings::new(SIZE, SIZE);
    let hg = medium(0.8);
    let (whole, _) = render(&ctx, &m, &b, &settings, &hg);
    let mut pass = BeamPass::new(&ctx, &settings).unwrap();
    let inputs = beam_inputs(&m, &b, &hg, None, None);
    let errors = ctx
        .submit_and_wait("beams apart", |cmd| {
            let early = pass
                .finish(cmd, Access::ShaderRead)
                .err()
                .map(|e| e.to_string());
            pass.record_draw(cmd, &inputs).expect("draw");
            let twice = pass.record_draw(cmd, &inputs).err().map(|e| e.to_string());
            let layout = pass
                .finish(cmd, Access::ColorAttachment)
                .err()
                .map(|e| e.to_string());
            pass.finish(cmd, Access::ShaderRead).expect("finish");
            [early, twice, layout]
        })
        .unwrap();
    for (e, want) in errors.iter().zip([
        "call record_draw first",
        "finish is missing",
        "ShaderRead or TransferRead",
    ]) {
        assert!(e.as_deref().is_some_and(|e| e.contains(want)), "{e:?}");
    }
    let apart = ctx
        .read_back_image::<[f32; 4]>(pass.outputs().radiance, Access::ShaderRead)
        .unwrap();
    assert!(whole.iter().any(|p| p[1] > 0.0), "no beams drawn");
    assert!(
        whole
            .iter()
            .zip(&apart)
            .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits)),
        "the image differs when drawn and finished apart"
    );
    drop((pass, b));
    assert_clean(ctx);
}
