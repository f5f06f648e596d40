// Step 4 of the method (beams.rs), tessellation control: the factor of water triangle
// gl_PrimitiveID from its compression ratio r, caustics_core::beam::TessellationPolicy:
// ceil(sqrt(r / reference_ratio)) clamped to [1, max_factor]. A triangle whose beam carries
// no light (a corner index out of range, a corner without a refracted hit, r not above the
// threshold, as caustics_core::beam::carries_light) gets level 0 and is culled.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "generated/shader_types.glsl"
#include "beams.glsl"

layout(vertices = 3) out;

layout(location = 0) in uint v_vertex[];
layout(location = 0) out uint c_vertex[];

void main() {
    c_vertex[gl_InvocationID] = v_vertex[gl_InvocationID];
    if (gl_InvocationID == 0) {
        float r = pc.ratios.f[gl_PrimitiveID];
        bool lit = r > max(pc.threshold, 0.0);
        for (int k = 0; k < 3; ++k) {
            uint v = v_vertex[k];
            lit = lit && v < pc.vertex_count && pc.refracted.v[v].w > 0.5;
        }
        float level = 0.0;
        if (lit) {
            float cap = float(clamp(pc.max_factor, 1u, 64u));
            float f = ceil(sqrt(r / pc.reference_ratio));
            level = clamp(f, 1.0, cap);
        }
        gl_TessLevelOuter[0] = level;
        gl_TessLevelOuter[1] = level;
        gl_TessLevelOuter[2] = level;
        gl_TessLevelInner[0] = level;
    }
}
