// Test shader of caustics-gpu's graphics pipelines: positions in clip space, w = 1.
#version 460

layout(location = 0) in vec3 in_position;

void main() {
    gl_Position = vec4(in_position, 1.0);
}
