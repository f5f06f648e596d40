// Buffer-reference arrays and the dispatch index shared by the trace workloads' shaders
// (crates/caustics-trace/src/workloads/). Every workload shader is a 1D job over `count`
// items in a 2D grid of 64-wide groups (one grid dimension holds at most 65535 groups).
// Needs GL_EXT_buffer_reference, trace_records.glsl and generated/shader_types.glsl.
#ifndef WORKLOAD_BUFFERS_GLSL
#define WORKLOAD_BUFFERS_GLSL

#define WORKLOAD_GROUP_SIZE 64

layout(buffer_reference, std430, buffer_reference_align = 16) buffer RayArray {
    GpuRay rays[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer HitArray {
    GpuHit hits[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) buffer Vec4Array {
    vec4 v[];
};

layout(buffer_reference, std430, buffer_reference_align = 4) buffer UintArray {
    uint u[];
};

layout(buffer_reference, std430, buffer_reference_align = 4) buffer FloatArray {
    float f[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer WaterVertexArray {
    WaterVertex v[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) writeonly buffer RefractedVertexArray {
    RefractedVertex v[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) buffer CausticsMapHitArray {
    CausticsMapHit h[];
};

// The item this invocation handles.
uint workload_index() {
    return gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * WORKLOAD_GROUP_SIZE;
}

// A ray every backend answers with a miss without tracing (empty interval, zero direction),
// for slots whose item has nothing to trace. The workloads keep their own per-ray data in
// pad0 and pad1, which the tracers ignore.
GpuRay null_ray(vec3 origin, uint mask) {
    return GpuRay(origin, 0.0, vec3(0.0), 0.0, mask, 0u, 0u, 0u);
}

#endif
