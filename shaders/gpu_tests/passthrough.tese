// Test shader of caustics-gpu's graphics pipelines: places each generated vertex at its
// barycentric position in the patch, so the sub-triangles tile the original triangle.
#version 460

layout(triangles, equal_spacing, ccw) in;

void main() {
    gl_Position = gl_TessCoord.x * gl_in[0].gl_Position + gl_TessCoord.y * gl_in[1].gl_Position
        + gl_TessCoord.z * gl_in[2].gl_Position;
}
