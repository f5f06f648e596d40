// Test shader of caustics-gpu's graphics pipelines: one flat colour from the push constants.
#version 460

layout(push_constant) uniform Push {
    vec4 color;
    float tess_level;
} pc;

layout(location = 0) out vec4 out_color;

void main() {
    out_color = pc.color;
}
