// Step 4 of the method (beams.rs), vertex stage: one control point per water-triangle corner.
// Drawn without vertex input, gl_VertexIndex = 3 t + k; passes on the corner's vertex index.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "generated/shader_types.glsl"
#include "beams.glsl"

layout(location = 0) out uint v_vertex;

void main() {
    v_vertex = pc.indices.u[gl_VertexIndex];
    gl_Position = vec4(0.0);
}
