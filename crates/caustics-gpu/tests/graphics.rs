//! Tests of images, barriers, dynamic rendering and graphics pipelines on the machine's
//! device (lavapipe in CI), validation on: a triangle drawn into an image and read back
//! matches a CPU coverage test; additive blending adds; the depth test keeps the nearest;
//! tessellation and geometry stages with patch lists cover the same texels; bad requests are
//! errors. Every test ends with no validation error and nothing leaked.

// Each test uses some of the shared declarations.
#[allow(dead_code)]
mod support;

use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{
    Access, Blend, ColorAttachment, ColorTarget, Context, DepthAttachment, DepthTarget,
    GraphicsPipeline, GraphicsPipelineDesc, Image, ImageBarrier, ImageDesc, MemoryLocation,
    Rendering, Tessellation, vk,
};
use support::layouts::TrianglePush;

const VERT: &[u8] = include_bytes!("../../../shaders/spirv/gpu_tests/triangle.vert.spv");
const FRAG: &[u8] = include_bytes!("../../../shaders/spirv/gpu_tests/triangle.frag.spv");
const TESC: &[u8] = include_bytes!("../../../shaders/spirv/gpu_tests/passthrough.tesc.spv");
const TESE: &[u8] = include_bytes!("../../../shaders/spirv/gpu_tests/passthrough.tese.spv");
const GEOM: &[u8] = include_bytes!("../../../shaders/spirv/gpu_tests/passthrough.geom.spv");

const WIDTH: u32 = 40;
const HEIGHT: u32 = 28;
const COLOR: vk::Format = vk::Format::R32G32B32A32_SFLOAT;
const DEPTH: vk::Format = vk::Format::D32_SFLOAT;

fn push(color: [f32; 4]) -> TrianglePush {
    TrianglePush {
        color,
        tess_level: 4.0,
        pad: [0.0; 3],
    }
}

/// A triangle in clip space whose edges pass no texel centre of the test image closely.
const TRIANGLE: [[f32; 3]; 3] = [[-0.83, -0.71, 0.5], [0.77, -0.42, 0.5], [-0.12, 0.88, 0.5]];

const BINDINGS: [vk::VertexInputBindingDescription; 1] = [vk::VertexInputBindingDescription {
    binding: 0,
    stride: 12,
    input_rate: vk::VertexInputRate::VERTEX,
}];
const ATTRIBUTES: [vk::VertexInputAttributeDescription; 1] =
    [vk::VertexInputAttributeDescription {
        location: 0,
        binding: 0,
        format: vk::Format::R32G32B32_SFLOAT,
        offset: 0,
    }];

/// Whether texel `(x, y)`'s centre is inside `tri` (clip space, Vulkan viewport), and how far
/// (in texels) it is from the nearest edge.
fn covered(tri: &[[f32; 3]; 3], x: u32, y: u32) -> (bool, f32) {
    let to_px = |p: [f32; 3]| {
        (
            (p[0] as f64 + 1.0) * 0.5 * WIDTH as f64,
            (p[1] as f64 + 1.0) * 0.5 * HEIGHT as f64,
        )
    };
    let (a, b, c) = (to_px(tri[0]), to_px(tri[1]), to_px(tri[2]));
    let p = (x as f64 + 0.5, y as f64 + 0.5);
    let edge = |u: (f64, f64), v: (f64, f64)| {
        let len = ((v.0 - u.0).powi(2) + (v.1 - u.1).powi(2)).sqrt();
        ((v.0 - u.0) * (p.1 - u.1) - (v.1 - u.1) * (p.0 - u.0)) / len
    };
    let e = [edge(a, b), edge(b, c), edge(c, a)];
    let inside = e.iter().all(|&d| d >= 0.0) || e.iter().all(|&d| d <= 0.0);
    let margin = e.iter().fold(f64::INFINITY, |m, d| m.min(d.abs()));
    (inside, margin as f32)
}

fn target(ctx: &Context, name: &str, format: vk::Format) -> Image {
    let usage = if format == DEPTH {
        vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | vk::ImageUsageFlags::SAMPLED
    } else {
        vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::SAMPLED
    };
    ctx.create_image(&ImageDesc {
        name,
        format,
        extent: vk::Extent2D {
            width: WIDTH,
            height: HEIGHT,
        },
        usage,
    })
    .expect("image")
}

fn pipeline(
    ctx: &Context,
    name: &str,
    blend: Option<Blend>,
    depth: Option<DepthAttachment>,
    tessellated: bool,
) -> GraphicsPipeline {
    let colors = [ColorAttachment {
        format: COLOR,
        blend,
    }];
    ctx.create_graphics_pipeline(&GraphicsPipelineDesc {
        name,
        vertex: VERT,
        fragment: Some(FRAG),
        tessellation: tessellated.then_some(Tessellation {
            control: TESC,
            evaluation: TESE,
            patch_control_points: 3,
        }),
        geometry: tessellated.then_some(GEOM),
        topology: if tessellated {
            vk::PrimitiveTopology::PATCH_LIST
        } else {
            vk::PrimitiveTopology::TRIANGLE_LIST
        },
        vertex_bindings: &BINDINGS,
        vertex_attributes: &ATTRIBUTES,
        push_constant_bytes: size_of::<TrianglePush>() as u32,
        color_attachments: &colors,
        depth,
        ..Default::default()
    })
    .expect("pipeline")
}

/// Draws `draws` (triangle, colour) into a cleared colour target (and a depth target cleared
/// to 1 when the pipeline tests depth) in one submission, and reads both back.
fn render(
    ctx: &Context,
    pipeline: &GraphicsPipeline,
    with_depth: bool,
    draws: &[([[f32; 3]; 3], [f32; 4])],
) -> (Vec<[f32; 4]>, Option<Vec<f32>>) {
    let color = target(ctx, "test colour target", COLOR);
    let depth = with_depth.then(|| target(ctx, "test depth target", DEPTH));
    let vertices: Vec<[f32; 3]> = draws.iter().flat_map(|(t, _)| *t).collect();
    let vertex_buffer = ctx
        .create_buffer_with_data(
            &vertices,
            vk::BufferUsageFlags::VERTEX_BUFFER,
            MemoryLocation::CpuToGpu,
            "test triangles",
        )
        .expect("vertex buffer");
    let rec = ctx.recorder();
    ctx.submit_and_wait("draw test triangles", |cmd| -> caustics_gpu::Result<()> {
        let mut barriers = vec![ImageBarrier::new(
            &color,
            Access::Nothing,
            Access::ColorAttachment,
        )];
        if let Some(d) = &depth {
            barriers.push(ImageBarrier::new(
                d,
                Access::Nothing,
                Access::DepthAttachment,
            ));
        }
        rec.barrier(cmd, &barriers, &[])?;
        rec.begin_rendering(
            cmd,
            &Rendering {
                name: "test triangles",
                colors: &[ColorTarget {
                    image: &color,
                    clear: Some([0.0; 4]),
                }],
                depth: depth.as_ref().map(|image| DepthTarget {
                    image,
                    clear: Some(1.0),
                }),
            },
        )?;
        pipeline.bind(cmd);
        unsafe {
            rec.device()
                .cmd_bind_vertex_buffers(cmd, 0, &[vertex_buffer.raw()], &[0])
        };
        for (i, (_, c)) in draws.iter().enumerate() {
            pipeline.push(cmd, &push(*c))?;
            unsafe { rec.device().cmd_draw(cmd, 3, 1, 3 * i as u32, 0) };
        }
        rec.end_rendering(cmd);
        let mut barriers = vec![ImageBarrier::new(
            &color,
            Access::ColorAttachment,
            Access::ShaderRead,
        )];
        if let Some(d) = &depth {
            barriers.push(ImageBarrier::new(
                d,
                Access::DepthAttachment,
                Access::ShaderRead,
            ));
        }
        rec.barrier(cmd, &barriers, &[])
    })
    .expect("submit")
    .expect("record");
    let colors = ctx
        .read_back_image::<[f32; 4]>(&color, Access::ShaderRead)
        .expect("read back colour");
    let depths = depth.as_ref().map(|d| {
        ctx.read_back_image::<f32>(d, Access::ShaderRead)
            .expect("read back depth")
    });
    (colors, depths)
}

/// Checks that exactly the texels covered by `TRIANGLE` hold `inside` and the rest 0.
fn check_coverage(texels: &[[f32; 4]], inside: [f32; 4]) {
    assert_eq!(texels.len(), (WIDTH * HEIGHT) as usize);
    let mut count = 0;
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let (covered, margin) = covered(&TRIANGLE, x, y);
            assert!(
                margin > 1e-3,
                "test triangle passes texel ({x}, {y}) closely"
            );
            let got = texels[(x + WIDTH * y) as usize];
            let want = if covered { inside } else { [0.0; 4] };
            assert_eq!(got, want, "texel ({x}, {y}), row {y} from NDC y = -1");
            count += covered as u32;
        }
    }
    assert!(count > 100, "the triangle covers {count} texels");
}

#[test]
fn triangle_is_drawn_and_read_back() {
    let ctx = validated_context();
    assert!(
        ctx.features().dynamic_rendering,
        "the device lacks dynamic rendering (Vulkan 1.3 or VK_KHR_dynamic_rendering)"
    );
    let p = pipeline(&ctx, "test triangle", None, None, false);
    let color = [1.0, 0.5, 0.25, 1.0];
    let (texels, _) = render(&ctx, &p, false, &[(TRIANGLE, color)]);
    check_coverage(&texels, color);
    drop(p);
    assert_clean(ctx);
}

#[test]
fn additive_blending_adds() {
    let ctx = validated_context();
    let p = pipeline(&ctx, "test additive", Some(Blend::Additive), None, false);
    let a = [0.25, 1.0, 0.0, 0.5];
    let b = [0.5, 2.0, 3.0, 0.25];
    let (texels, _) = render(&ctx, &p, false, &[(TRIANGLE, a), (TRIANGLE, b)]);
    check_coverage(&texels, [0.75, 3.0, 3.0, 0.75]);
    drop(p);
    assert_clean(ctx);
}

#[test]
fn depth_test_keeps_the_nearest() {
    let ctx = validated_context();
    let depth = Some(DepthAttachment {
        format: DEPTH,
        compare: Some(vk::CompareOp::LESS),
        write: true,
    });
    let p = pipeline(&ctx, "test depth", None, depth, false);
    let at = |z: f32| TRIANGLE.map(|v| [v[0], v[1], z]);
    let (texels, depths) = render(
        &ctx,
        &p,
        true,
        &[
            (at(0.5), [1.0; 4]),
            (at(0.7), [2.0; 4]),
            (at(0.25), [3.0; 4]),
            (at(0.4), [4.0; 4]),
        ],
    );
    check_coverage(&texels, [3.0; 4]);
    let depths = depths.expect("depth read back");
    for (i, (t, d)) in texels.iter().zip(&depths).enumerate() {
        let want = if t[0] == 3.0 { 0.25 } else { 1.0 };
        assert_eq!(*d, want, "depth of texel {i}");
    }
    drop(p);
    assert_clean(ctx);
}

#[test]
fn tessellation_and_geometry_stages_cover_the_same_texels() {
    let ctx = validated_context();
    let f = *ctx.features();
    assert!(
        f.tessellation_shader && f.geometry_shader,
        "the device lacks tessellation ({}) or geometry ({}) shaders",
        f.tessellation_shader,
        f.geometry_shader
    );
    // Additive blending shows any texel the sub-triangles cover twice.
    let p = pipeline(&ctx, "test tessellated", Some(Blend::Additive), None, true);
    assert!(p.push_constant_stages().contains(
        vk::ShaderStageFlags::VERTEX
            | vk::ShaderStageFlags::TESSELLATION_CONTROL
            | vk::ShaderStageFlags::TESSELLATION_EVALUATION
            | vk::ShaderStageFlags::GEOMETRY
            | vk::ShaderStageFlags::FRAGMENT
    ));
    let color = [0.5, 0.25, 1.0, 1.0];
    let (texels, _) = render(&ctx, &p, false, &[(TRIANGLE, color)]);
    check_coverage(&texels, color);
    drop(p);
    assert_clean(ctx);
}

#[test]
fn bad_requests_are_errors() {
    let ctx = validated_context();
    let colors = [ColorAttachment {
        format: COLOR,
        blend: None,
    }];
    let base = GraphicsPipelineDesc {
        name: "bad",
        vertex: VERT,
        fragment: Some(FRAG),
        vertex_bindings: &BINDINGS,
        vertex_attributes: &ATTRIBUTES,
        push_constant_bytes: size_of::<TrianglePush>() as u32,
        color_attachments: &colors,
        ..Default::default()
    };
    let tess = Tessellation {
        control: TESC,
        evaluation: TESE,
        patch_control_points: 3,
    };
    let cases: [(GraphicsPipelineDesc, &str); 6] = [
        (
            GraphicsPipelineDesc {
                vertex: &[],
                ..base
            },
            "vertex shader is required",
        ),
        (
            GraphicsPipelineDesc {
                topology: vk::PrimitiveTopology::PATCH_LIST,
                ..base
            },
            "PATCH_LIST needs tessellation",
        ),
        (
            GraphicsPipelineDesc {
                tessellation: Some(tess),
                ..base
            },
            "needs topology PATCH_LIST",
        ),
        (
            GraphicsPipelineDesc {
                tessellation: Some(Tessellation {
                    patch_control_points: 0,
                    ..tess
                }),
                topology: vk::PrimitiveTopology::PATCH_LIST,
                ..base
            },
            "control points per patch",
        ),
        (
            GraphicsPipelineDesc {
                push_constant_bytes: 6,
                ..base
            },
            "multiple of 4",
        ),
        (
            GraphicsPipelineDesc {
                fragment: Some(&[3, 2, 1]),
                ..base
            },
            "cargo xtask shaders",
        ),
    ];
    for (desc, message) in cases {
        let e = ctx
            .create_graphics_pipeline(&desc)
            .err()
            .unwrap_or_else(|| panic!("expected an error containing `{message}`"));
        assert!(e.to_string().contains(message), "{e}");
    }

    let extent = |width, height| vk::Extent2D { width, height };
    for (w, h) in [(0, 4), (4, 0), (1 << 20, 4)] {
        let e = ctx
            .create_image(&ImageDesc {
                name: "bad size",
                format: COLOR,
                extent: extent(w, h),
                usage: vk::ImageUsageFlags::COLOR_ATTACHMENT,
            })
            .err()
            .expect("bad size must fail");
        assert!(e.to_string().contains("each side must be 1 to"), "{e}");
    }
    // A format that cannot be a depth attachment on any device.
    let e = ctx
        .create_image(&ImageDesc {
            name: "bad usage",
            format: vk::Format::R32G32B32A32_SFLOAT,
            extent: extent(4, 4),
            usage: vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
        })
        .err()
        .expect("a colour format as depth attachment must fail");
    assert!(e.to_string().contains("not supported"), "{e}");

    // Attachments of different sizes, and a colour image used as depth, are refused before
    // anything is recorded.
    let a = target(&ctx, "colour a", COLOR);
    let small = ctx
        .create_image(&ImageDesc {
            name: "colour small",
            format: COLOR,
            extent: extent(8, 8),
            usage: vk::ImageUsageFlags::COLOR_ATTACHMENT,
        })
        .expect("image");
    let rec = ctx.recorder();
    let results = ctx
        .submit_and_wait("bad renderings", |cmd| {
            let mismatched = rec.begin_rendering(
                cmd,
                &Rendering {
                    name: "mismatched",
                    colors: &[
                        ColorTarget {
                            image: &a,
                            clear: None,
                        },
                        ColorTarget {
                            image: &small,
                            clear: None,
                        },
                    ],
                    depth: None,
                },
            );
            let colour_as_depth = rec.begin_rendering(
                cmd,
                &Rendering {
                    name: "colour as depth",
                    colors: &[],
                    depth: Some(DepthTarget {
                        image: &a,
                        clear: Some(1.0),
                    }),
                },
            );
            let back_to_nothing = rec.barrier(
                cmd,
                &[ImageBarrier::new(&a, Access::Nothing, Access::Nothing)],
                &[],
            );
            [mismatched, colour_as_depth, back_to_nothing]
        })
        .expect("submit");
    for (r, message) in results.iter().zip([
        "the others",
        "no depth attachment",
        "back to Access::Nothing",
    ]) {
        let e = r.as_ref().expect_err("must fail");
        assert!(e.to_string().contains(message), "{e}");
    }
    let e = ctx
        .read_back_image::<[f32; 4]>(&a, Access::Nothing)
        .expect_err("an unwritten image has nothing to read back");
    assert!(e.to_string().contains("never been written"), "{e}");
    drop((a, small));
    assert_clean(ctx);
}
